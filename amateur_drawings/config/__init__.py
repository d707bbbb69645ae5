"""Typed configs: YAML files with ``_base_`` inheritance and command-line overrides, validated by pydantic.

See :mod:`amateur_drawings.config.loader` for the rules. Typical use::

    resolved = load_config("configs/exp.yaml", RootConfig, overrides=["train.lr=0.01"])
    dump_resolved(resolved, work_dir)  # work_dir/config.resolved.yaml, with the hash in its header
"""

import importlib

#: Each public name and its module, imported on first use (PEP 562): ``amateur_drawings.config.shipped`` (which
#: every CLI module reads at start-up) and ``.base`` come without the loader.
_MODULE_OF = {"StrictModel": "base", "ConfigError": None}
_MODULE_OF.update({name: "loader" for name in (
    "RESOLVED_FILE_NAME", "ResolvedConfig", "apply_overrides", "canonical_json", "dump_resolved", "load_config",
    "load_yaml_tree", "merge_trees", "parse_override", "validate")})


def __getattr__(name: str):
    if name not in _MODULE_OF:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    module = _MODULE_OF[name]
    source = importlib.import_module("amateur_drawings.errors" if module is None else f"{__name__}.{module}")
    value = getattr(source, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_MODULE_OF))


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
    "validate",
]
