"""The one config loader: YAML files with ``_base_`` inheritance, command-line overrides, typed validation.

A config is resolved in four steps, each a plain function:

1. :func:`load_yaml_tree` reads a YAML file. ``_base_`` (a path or a list of paths, relative to the file) names
   files merged first, in order; the file itself is then deep-merged over them. Mappings merge key by key;
   everything else, lists included, replaces. A mapping with ``_delete_: true`` replaces the inherited mapping
   instead of merging into it (mmengine semantics). A ``_base_`` inside a mapping (``task: {model: {_base_:
   ../_base_/models/x.yaml}}``) does the same at that key: the named files, merged in order, are that mapping's
   base, under its own keys (so one model fragment serves every config that trains it).
2. :func:`apply_overrides` merges ``KEY=VALUE`` strings (``train.lr=0.01``, ``data.sizes=[10,100]``) over the
   tree by the same rules; each override acts like one more file on top.
3. :func:`validate` builds the pydantic model and turns every validation problem into one line of one
   :class:`ConfigError`, naming the file the key came from and suggesting the key you probably meant.
4. :func:`load_config` does all three and returns a :class:`ResolvedConfig`; :func:`dump_resolved` writes it
   into the run's work directory.

The YAML dialect is PyYAML's safe loader, changed so that the tree is always plain JSON: only
``true``/``false`` are booleans (``yes``, ``on`` stay strings), ``1e-4`` is a float, dates stay strings. A key
given twice in one mapping is an error rather than silently taking the last value.

Every YAML file the toolkit reads (project configs, ``char_cfg.yaml``, the reference's scene, motion and retarget
configs, ours, sweep folders' resolved configs) goes through :func:`read_yaml_file`: aliases may add at most
:data:`~amateur_drawings.safety.limits.MAX_YAML_ALIAS_NODES` nodes by repetition (a nine-line "billion laughs"
file adds 387 M), an alias inside its own anchor (a recursive document) and nesting deeper than Python's stack
are refused, each as one :class:`ConfigError` line naming the file.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import logging
import math
import os
import re
import typing
from collections.abc import Mapping, Sequence, Set
from dataclasses import dataclass, field
from pathlib import Path
from types import NoneType, UnionType
from typing import Any, Generic, TypeVar

import yaml

from amateur_drawings.errors import ConfigError
from amateur_drawings.util.fileio import atomic_write_text, read_bounded_text
from amateur_drawings.safety.limits import MAX_YAML_ALIAS_NODES, MAX_YAML_DEPTH

logger = logging.getLogger(__name__)

BASE_KEY = "_base_"
DELETE_KEY = "_delete_"
RESOLVED_FILE_NAME = "config.resolved.yaml"

# pydantic is imported where a config is validated: reading a YAML file (a character's char_cfg.yaml) needs none of it.
ModelT = TypeVar("ModelT", bound="pydantic.BaseModel")
PathLike = str | os.PathLike


# --- The YAML dialect ----------------------------------------------------------------------------------------

_BOOL_TAG = "tag:yaml.org,2002:bool"
_FLOAT_TAG = "tag:yaml.org,2002:float"
_TIMESTAMP_TAG = "tag:yaml.org,2002:timestamp"
# PyYAML follows YAML 1.1, whose floats need a dot and a signed exponent: without this rule `1e-4` is a string.
_EXPONENT_FLOAT = re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$")


class _YamlLoader(yaml.SafeLoader):
    """Safe loader whose values are plain JSON types, which rejects a key given twice in one mapping, and which
    refuses alias expansion beyond :data:`MAX_YAML_ALIAS_NODES` nodes and recursive aliases before constructing."""

    _depth = 0

    def compose_node(self, parent, index):
        # PyYAML's scanner is quadratic in the depth of flow nesting (`[[[[...`): 2,000 levels took 5 s before
        # Python's recursion limit stopped it; configs nest a few levels.
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                raise _AliasError(f"nested more than {MAX_YAML_DEPTH} levels deep (the limit on YAML nesting)",
                                  self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def get_single_data(self):
        node = self.get_single_node()
        if node is None:
            return None
        _check_aliases(node)
        return self.construct_document(node)

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            if isinstance(key_node, yaml.ScalarNode):
                key = self.construct_object(key_node)
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key!r}", key_node.start_mark
                    )
                seen.add(key)
        return super().construct_mapping(node, deep)


_YamlLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag not in (_BOOL_TAG, _TIMESTAMP_TAG)]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_YamlLoader.add_implicit_resolver(_BOOL_TAG, re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF"))
_YamlLoader.add_implicit_resolver(_FLOAT_TAG, _EXPONENT_FLOAT, list("-+0123456789"))


class _YamlDumper(yaml.SafeDumper):
    """Safe dumper that quotes every string our loader (or plain YAML 1.1) would read as something else."""


_YamlDumper.add_implicit_resolver(_FLOAT_TAG, _EXPONENT_FLOAT, list("-+0123456789"))


class _AliasError(yaml.YAMLError):
    """What the alias and nesting limits refuse (reported like a syntax error: line, column, problem)."""

    def __init__(self, problem: str, mark):
        super().__init__(problem)
        self.problem, self.problem_mark = problem, mark


def _children(node: yaml.Node) -> list:
    if isinstance(node, yaml.SequenceNode):
        return node.value
    if isinstance(node, yaml.MappingNode):
        return [part for pair in node.value for part in pair]
    return []


def _check_aliases(root: yaml.Node) -> None:
    """Count the nodes the document has once its aliases are expanded (a node reached twice counts twice), without
    expanding anything; refuse a node that contains itself. Iterative: deep documents do not recurse."""
    expanded: dict[int, int] = {}  # id(node) -> its expanded size, capped past the budget
    distinct = 0
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            on_path.discard(key)
            expanded[key] = min(1 + sum(expanded[id(child)] for child in _children(node)), 2 ** 62)
            continue
        if key in expanded:
            continue
        if key in on_path:
            raise _AliasError("an alias refers to a node that contains it (a recursive anchor)", node.start_mark)
        distinct += 1
        on_path.add(key)
        stack.append((node, True))
        for child in _children(node):
            if id(child) in on_path:
                raise _AliasError("an alias refers to a node that contains it (a recursive anchor)",
                                  child.start_mark)
            if id(child) not in expanded:
                stack.append((child, False))
    if expanded[id(root)] - distinct > MAX_YAML_ALIAS_NODES:
        raise _AliasError(f"aliases repeat more than {MAX_YAML_ALIAS_NODES:,} nodes (the limit on YAML alias "
                          f"expansion; an alias bomb?)", root.start_mark)


def _parse_yaml(text: str, where: str, loader: type = _YamlLoader) -> Any:
    try:
        return yaml.load(text, Loader=loader)  # noqa: S506 (_YamlLoader or a subclass: safe)
    except RecursionError:
        raise ConfigError(f"{where}: YAML nested too deeply to read") from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        position = f" line {mark.line + 1}, column {mark.column + 1}:" if mark is not None else ""
        problem = getattr(error, "problem", None) or str(error)
        context, context_mark = getattr(error, "context", None), getattr(error, "context_mark", None)
        if context and context_mark is not None and context_mark.line != getattr(mark, "line", None):
            problem += f" ({context} on line {context_mark.line + 1})"  # the real mistake is often there
        kind = "YAML limit" if isinstance(error, _AliasError) else "YAML syntax error"
        raise ConfigError(f"{where}:{position} {kind}: {problem}") from None


# --- Trees, where their keys came from, and merging ---------------------------------------------------------


@dataclass
class _Layer:
    """A config tree plus, for every key path in it, the file (or override) that set it: errors cite it."""

    data: dict
    origins: dict[tuple, str] = field(default_factory=dict)


def _dotted(path: Sequence) -> str:
    """``('data', 'sizes', 1)`` -> ``data.sizes[1]``."""
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text or "(top level)"


def _layer(data: Mapping, source: str) -> _Layer:
    """Check a raw tree (string keys, plain values, ``_delete_`` only as true/false) and record its origins."""
    origins: dict[tuple, str] = {}

    def check(value: Any, path: tuple, in_list: bool) -> None:
        if isinstance(value, Mapping):
            for key, item in value.items():
                here = (*path, key)
                if not isinstance(key, str):
                    raise ConfigError(f"{source}: {_dotted(here)}: key {key!r} is not a string; quote it")
                if key == BASE_KEY:
                    raise ConfigError(f"{source}: {_dotted(here)}: '_base_' names config files; it is only "
                                      "allowed in a config file")
                if key == DELETE_KEY and in_list:
                    raise ConfigError(f"{source}: {_dotted(here)}: '_delete_' has no effect inside a list")
                if key == DELETE_KEY and not isinstance(item, bool):
                    raise ConfigError(f"{source}: {_dotted(here)}: '_delete_' must be true or false")
                if not in_list:
                    origins[here] = source
                check(item, here, in_list)
        elif isinstance(value, (list, tuple)):
            for index, item in enumerate(value):
                check(item, (*path, index), True)
        elif not (value is None or isinstance(value, (str, bool, int)) or _finite_float(value)):
            raise ConfigError(
                f"{source}: {_dotted(path)}: {value!r} is not a plain value "
                "(string, integer, finite float, true/false, null, list or mapping)"
            )

    check(data, (), False)
    return _Layer(data, origins)


def _finite_float(value: Any) -> bool:
    return isinstance(value, float) and math.isfinite(value)


def _plain_copy(value: Any) -> Any:
    """Deep copy with ``_delete_`` markers dropped and tuples made lists (the tree stays plain JSON)."""
    if isinstance(value, Mapping):
        return {key: _plain_copy(item) for key, item in value.items() if key != DELETE_KEY}
    if isinstance(value, (list, tuple)):
        return [_plain_copy(item) for item in value]
    return value


def _merge(into: _Layer, layer: _Layer) -> None:
    """Deep-merge ``layer`` over ``into``, in place; ``into`` must own its data (it never shares with ``layer``)."""

    def merge(target: dict, update: Mapping, path: tuple) -> None:
        for key, value in update.items():
            if key == DELETE_KEY:
                continue
            here = (*path, key)
            if isinstance(value, Mapping) and isinstance(target.get(key), dict) and value.get(DELETE_KEY) is not True:
                merge(target[key], value, here)
                continue
            target[key] = _plain_copy(value)
            for stale in [p for p in into.origins if p[: len(here)] == here]:
                del into.origins[stale]
            into.origins.update((p, s) for p, s in layer.origins.items() if p[: len(here)] == here)

    if layer.data.get(DELETE_KEY) is True:  # `_delete_: true` at the top of a file: its bases are dropped
        into.data.clear()
        into.origins.clear()
    merge(into.data, layer.data, ())


def merge_trees(base: Mapping, update: Mapping) -> dict:
    """Return ``update`` deep-merged over ``base`` by the ``_base_`` rules; neither input is modified."""
    merged = _Layer({}, {})
    _merge(merged, _layer(base, "base"))
    _merge(merged, _layer(update, "update"))
    return merged.data


# --- Files ---------------------------------------------------------------------------------------------------


def read_yaml_file(path: PathLike, loader: type = _YamlLoader, what: str = "file") -> Any:
    """The one way a YAML file is read: the data in ``path`` (the dialect and the alias limits above), or one
    :class:`ConfigError` line naming the file (``what`` it is, in the messages)."""
    path = Path(path)
    return _parse_yaml(read_bounded_text(path, what, ConfigError), str(path), loader)


def _read_yaml_mapping(path: Path, loader: type = _YamlLoader) -> dict:
    data = read_yaml_file(path, loader, "config file")
    if data is None:  # an empty file is an empty config
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of keys to values, not a {type(data).__name__}")
    return data


def _load_file(path: Path, chain: tuple[Path, ...] = (), under: _Layer | None = None) -> tuple[_Layer, list[Path]]:
    """Resolve one file: its bases (each resolved on its own) merged in order, then the file over them."""
    if path.resolve() in [p.resolve() for p in chain]:
        raise ConfigError("_base_ cycle: " + " -> ".join(str(p) for p in (*chain, path)))
    layer, sources = _resolve_mapping(_read_yaml_mapping(path), (), path, chain, under)
    return layer, [*sources, path.resolve()]


def _resolve_mapping(data: dict, here: tuple, path: Path, chain: tuple[Path, ...],
                     under: _Layer | None = None) -> tuple[_Layer, list[Path]]:
    """A mapping of ``path`` at key path ``here`` with every ``_base_`` in it resolved: its own bases merged in
    order (``under`` first, for the top of a file), then the mapping over them. Returns the layer (rooted at the
    mapping) and the files read."""
    bases = data.pop(BASE_KEY, [])
    if isinstance(bases, str):
        bases = [bases]
    if not isinstance(bases, list) or not all(isinstance(base, str) and base for base in bases):
        where = f"{path}: {_dotted(here)}" if here else str(path)
        raise ConfigError(f"{where}: _base_ must be a path or a list of paths, got {bases!r}")
    sources: list[Path] = []  # in merge order: this mapping's bases, then the bases inside it
    nested_sources: list[Path] = []
    children: dict[str, _Layer] = {}
    for key, value in data.items():
        if isinstance(value, dict) and _holds_base(value):
            children[key], child_sources = _resolve_mapping(dict(value), (*here, key), path, chain)
            nested_sources += child_sources
    own = _layer({key: (children[key].data if key in children else value) for key, value in data.items()},
                 str(path))
    for key, child in children.items():  # keys a nested base put there cite the file they came from
        own.origins.update(((key, *sub), source) for sub, source in child.origins.items())
    merged = under if under is not None else _Layer({}, {})
    for base in bases:
        base_path = Path(os.path.normpath(path.parent / base))
        if not base_path.is_file():
            where = f"{path}: {_dotted(here)}" if here else str(path)
            raise ConfigError(f"{where}: _base_ {base!r} not found (looked for {base_path})")
        base_layer, base_sources = _load_file(base_path, (*chain, path))
        _merge(merged, base_layer)
        sources += base_sources
    # Inside a file, `_delete_: true` replaces what the file's bases put at this key, not the mapping's own bases:
    # merge without it, then mark the result again for the merge of the file over its bases.
    delete = bool(here) and own.data.get(DELETE_KEY) is True
    if delete:
        own.data = {key: value for key, value in own.data.items() if key != DELETE_KEY}
    _merge(merged, own)
    if delete:
        merged.data[DELETE_KEY] = True
    return merged, sources + nested_sources


def _holds_base(value: Any) -> bool:
    """Whether a ``_base_`` key sits anywhere in this mapping (lists aside: a base has no meaning there)."""
    return isinstance(value, dict) and (BASE_KEY in value or any(_holds_base(item) for item in value.values()))


def load_yaml_tree(path: PathLike) -> dict:
    """Read a YAML config file with its ``_base_`` files merged in; returns a plain dict."""
    return _load_file(Path(path))[0].data


# --- Command-line overrides ----------------------------------------------------------------------------------


def parse_override(text: str) -> tuple[tuple[str, ...], Any]:
    """Split ``"train.lr=0.01"`` into ``(("train", "lr"), 0.01)``; the value is parsed as YAML."""
    key, sep, raw_value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"override {text!r}: expected KEY=VALUE, for example train.lr=0.01")
    keys = tuple(part.strip() for part in key.split("."))
    if not all(keys):
        raise ConfigError(f"override {text!r}: key {key!r} has an empty part")
    if "[" in key or "]" in key:
        raise ConfigError(f"override {text!r}: list items cannot be set one by one; set the whole list: a.b=[1,2]")
    if BASE_KEY in keys or DELETE_KEY in keys:
        raise ConfigError(f"override {text!r}: '_base_' and '_delete_' cannot be override keys")
    try:
        value = _parse_yaml(raw_value, f"override {text!r}")
    except ConfigError as error:
        raise ConfigError(f"{error} (quote a string value: name='@text')") from None
    return keys, value


def _apply_overrides(into: _Layer, overrides: Sequence[str]) -> None:
    if isinstance(overrides, str):
        raise TypeError("overrides must be a sequence of 'KEY=VALUE' strings, not one string")
    for text in overrides:
        keys, value = parse_override(text)
        for key in reversed(keys):
            value = {key: value}
        _merge(into, _layer(value, f"override {text!r}"))


def apply_overrides(tree: Mapping, overrides: Sequence[str]) -> dict:
    """Return a copy of ``tree`` with each ``KEY=VALUE`` override merged over it, in order.

    Dotted keys create nested mappings as needed. A mapping value merges like a file does
    (``model={depth: 50}`` keeps the other model keys; add ``_delete_: true`` to replace them).
    """
    merged = _Layer(_plain_copy(tree), {})
    _apply_overrides(merged, overrides)
    return merged.data


# --- Validation ----------------------------------------------------------------------------------------------


def _unwrap(annotation: Any) -> Any:
    """Strip ``Annotated[...]`` and ``Optional[...]`` (pydantic adds no location step for either)."""
    while True:
        if typing.get_origin(annotation) is typing.Annotated:
            annotation = typing.get_args(annotation)[0]
        elif len(_union_members(annotation)) == 1:
            annotation = _union_members(annotation)[0]
        else:
            return annotation


def _union_members(annotation: Any) -> list:
    if typing.get_origin(annotation) in (typing.Union, UnionType):
        return [member for member in typing.get_args(annotation) if member is not NoneType]
    return []


def _is_model(annotation: Any) -> bool:
    import pydantic

    return isinstance(annotation, type) and issubclass(annotation, pydantic.BaseModel)


def _union_member_for_tag(members: list, tag: Any) -> tuple[Any, str]:
    """Pick the union member pydantic tagged an error with; returns it (None if unknown) and a note."""
    import pydantic

    for member in members:  # discriminated unions tag with the discriminator value the user wrote: no note
        metadata = getattr(member, "__metadata__", ())
        if any(isinstance(item, pydantic.Tag) and item.tag == tag for item in metadata):
            return _unwrap(member), ""
        member = _unwrap(member)
        if _is_model(member):
            for info in member.model_fields.values():
                literal = typing.get_origin(info.annotation) is typing.Literal
                if literal and str(tag) in map(str, typing.get_args(info.annotation)):
                    return member, ""
    for member in map(_unwrap, members):  # plain unions tag with the class name: say which member failed
        if _is_model(member) and member.__name__ == tag:
            return member, f" (as {tag})"
    return None, f" (as {tag})"


def _child_annotation(annotation: Any, key: Any) -> Any:
    """The type of ``annotation[key]``, or None when it cannot be told."""
    if _is_model(annotation):
        for name, info in annotation.model_fields.items():
            if key in (name, info.alias, info.validation_alias):
                return info.annotation
        return None
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if not isinstance(origin, type) or not args:
        return None
    if issubclass(origin, Mapping):
        return args[-1]
    if issubclass(origin, tuple) and isinstance(key, int):
        return args[0] if args[-1] is Ellipsis else (args[key] if key < len(args) else None)
    if issubclass(origin, (Sequence, Set)) and isinstance(key, int):
        return args[0]
    return None


def _model_keys(annotation: Any) -> list[str]:
    if not _is_model(annotation):
        return []
    keys = []
    for name, info in annotation.model_fields.items():
        keys += [name] + ([info.alias] if isinstance(info.alias, str) and info.alias != name else [])
    return keys


def _locate(model_cls: type, loc: Sequence) -> tuple[tuple, list[str], str]:
    """Follow a pydantic error location through the model's field types.

    Returns the location as a path in the tree (union member tags removed), the keys allowed in the mapping
    that holds the last key (empty when unknown) and a note naming the union member tried, if any.
    """
    path: list = []
    allowed: list[str] = []
    note = ""
    annotation: Any = model_cls
    for key in loc:
        annotation = _unwrap(annotation)
        members = _union_members(annotation)
        if members:  # a union of two or more types: pydantic put the member's tag here
            annotation, note = _union_member_for_tag(members, key)
            continue
        allowed = _model_keys(annotation)
        path.append(key)
        annotation = _child_annotation(annotation, key)
    return tuple(path), allowed, note


def _describe(error: dict, allowed: list[str], key: Any) -> str:
    if error["type"] == "extra_forbidden":
        close = difflib.get_close_matches(str(key), allowed, n=1)
        if close:
            return f"unknown key (did you mean {close[0]!r}?)"
        return f"unknown key (known keys: {', '.join(allowed)})" if allowed else "unknown key"
    if error["type"] == "missing":
        return "required key is missing"
    if isinstance(error.get("input"), Mapping):  # a whole section: too long to quote
        return error["msg"]
    value = repr(error.get("input"))
    return f"{error['msg']} (got {value if len(value) <= 60 else value[:57] + '...'})"


def _origin(origins: Mapping[tuple, str], path: tuple, fallback: str | None) -> str | None:
    for end in range(len(path), 0, -1):
        if path[:end] in origins:
            return origins[path[:end]]
    return fallback


def _validate(layer: _Layer, model_cls: type[ModelT], fallback: str | None) -> ModelT:
    import pydantic

    try:
        return model_cls.model_validate(layer.data)
    except pydantic.ValidationError as validation_error:
        lines: list[str] = []
        for error in validation_error.errors():
            path, allowed, note = _locate(model_cls, error["loc"])
            where = _origin(layer.origins, path, fallback)
            message = f"{_dotted(path)}: {_describe(error, allowed, path[-1] if path else None)}{note}"
            line = f"{where}: {message}" if where else message
            if line not in lines:  # plain unions repeat a problem once per member
                lines.append(line)
        if len(lines) == 1:
            raise ConfigError(lines[0]) from None
        raise ConfigError(f"{len(lines)} config problems:\n  " + "\n  ".join(lines)) from None


def validate(tree: Mapping, model_cls: type[ModelT], source: PathLike | None = None) -> ModelT:
    """Build ``model_cls`` from ``tree``; every problem becomes one line of one :class:`ConfigError`.

    Lines read ``source: train.lrr: unknown key (did you mean 'lr'?)``. ``_delete_`` markers are dropped first.
    """
    source_name = None if source is None else str(source)
    _layer(tree, source_name or "config")  # only for its checks: string keys, plain values
    return _validate(_Layer(_plain_copy(tree), {}), model_cls, source_name)


# --- Resolved configs ----------------------------------------------------------------------------------------


def canonical_json(tree: Mapping) -> str:
    """The text the config hash is taken of: JSON with sorted keys, no spaces, non-ASCII kept, UTF-8."""
    return json.dumps(tree, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)


@dataclass(frozen=True)
class ResolvedConfig(Generic[ModelT]):
    """A validated config, its resolved tree (every default filled in) and that tree's hash.

    ``sha256`` is the SHA-256 of :func:`canonical_json` of ``tree``; it covers defaults, so a default changed
    in code changes the hash. ``tree`` is a fresh copy on every access: the config itself never changes.
    """

    model: ModelT
    sha256: str
    sources: tuple[Path, ...]  # the files merged, as absolute paths, in merge order (bases first)
    overrides: tuple[str, ...]
    tree_json: str = field(repr=False)  # the tree in model field order, as JSON

    @property
    def tree(self) -> dict:
        return json.loads(self.tree_json)


def load_config(
    path: PathLike | None,
    model_cls: type[ModelT],
    overrides: Sequence[str] = (),
    defaults: Mapping | None = None,
) -> ResolvedConfig[ModelT]:
    """Resolve a config: ``defaults``, then the file at ``path`` (with its bases), then ``overrides``; validate.

    ``path=None`` resolves ``defaults`` and overrides alone (the model's own defaults fill in the rest). A
    ``configs/...`` path missing from the working directory is the shipped config of that name
    (:func:`amateur_drawings.config.shipped.resolve_config_path`).
    """
    from amateur_drawings.config.shipped import resolve_config_path

    layer = _Layer({}, {})
    if defaults is not None:
        _merge(layer, _layer(defaults, "defaults"))
    sources: list[Path] = []
    if path is not None:
        path = resolve_config_path(path)
        layer, sources = _load_file(Path(path), under=layer)
    _apply_overrides(layer, overrides)
    model = _validate(layer, model_cls, str(path) if path is not None else None)

    tree = model.model_dump(mode="json", by_alias=True)
    try:
        sha256 = hashlib.sha256(canonical_json(tree).encode("utf-8")).hexdigest()
    except ValueError as error:  # inf or nan somewhere, from a default: JSON cannot hold it
        raise ConfigError(f"{path or 'config'}: the resolved config is not plain JSON: {error}") from None
    logger.debug("resolved config %s (sha256 %s)", path or "from defaults", sha256)
    return ResolvedConfig(
        model=model,
        sha256=sha256,
        sources=tuple(sources),
        overrides=tuple(overrides),
        tree_json=json.dumps(tree, ensure_ascii=False),
    )


def dump_resolved(resolved: ResolvedConfig, work_dir: PathLike) -> Path:
    """Write ``work_dir/config.resolved.yaml`` atomically: the full tree, with hash, sources and overrides
    in a header comment. ``load_config`` on that file gives back the same model and hash."""
    header = [
        "# Resolved config: every default filled in. Load it with amateur_drawings.config.load_config.",
        f"# sha256: {resolved.sha256} (of the canonical JSON of this tree: sorted keys, no spaces, UTF-8)",
        *(f"# source: {source}" for source in resolved.sources),
        *(f"# override: {override!r}" for override in resolved.overrides),
    ]
    body = yaml.dump(resolved.tree, Dumper=_YamlDumper, sort_keys=False, allow_unicode=True, default_flow_style=False)
    return atomic_write_text(Path(work_dir) / RESOLVED_FILE_NAME, "\n".join(header) + "\n" + body)
