"""Typed configs: YAML files with ``_base_`` inheritance and command-line overrides, validated by pydantic.

See :mod:`amateur_drawings.config.loader` for the rules. Typical use::

    resolved = load_config("configs/exp.yaml", RootConfig, overrides=["train.lr=0.01"])
    dump_resolved(resolved, work_dir)  # work_dir/config.resolved.yaml, with the hash in its header
"""

from amateur_drawings.config.base import StrictModel
from amateur_drawings.config.loader import (
    RESOLVED_FILE_NAME,
    ResolvedConfig,
    apply_overrides,
    canonical_json,
    dump_resolved,
    load_config,
    load_yaml_tree,
    merge_trees,
    parse_override,
    validate,
)
from amateur_drawings.errors import ConfigError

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
