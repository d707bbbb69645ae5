"""Typed configs: YAML files with ``_base_`` inheritance and command-line overrides, validated by pydantic.

See :mod:`amateur_drawings.config.loader` for the rules. Typical use::

    resolved = load_config("configs/exp.yaml", RootConfig, overrides=["train.lr=0.01"])
    dump_resolved(resolved, work_dir)  # work_dir/config.resolved.yaml, with the hash in its header
"""

from amateur_drawings.util.lazy_exports import lazy_exports

#: Each public name and its module, imported on first use: ``amateur_drawings.config.shipped`` (which every CLI module
#: reads at start-up) and ``.base`` come without the loader.
_MODULE_OF = {"StrictModel": "amateur_drawings.config.base", "ConfigError": "amateur_drawings.errors"}
_MODULE_OF.update({name: "amateur_drawings.config.loader" for name in (
    "RESOLVED_FILE_NAME", "ResolvedConfig", "apply_overrides", "canonical_json", "dump_resolved", "load_config",
    "load_yaml_tree", "merge_trees", "parse_override", "read_yaml_file", "validate")})
__getattr__, __dir__ = lazy_exports(globals(), _MODULE_OF)

__all__ = [
    "ConfigError",
    "RESOLVED_FILE_NAME",
    "ResolvedConfig",
    "StrictModel",
    "apply_overrides",
    "canonical_json",
    "dump_resolved",
    "load_config",
    "load_yaml_tree",
    "merge_trees",
    "parse_override",
    "read_yaml_file",
    "validate",
]
