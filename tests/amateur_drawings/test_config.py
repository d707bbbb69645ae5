"""Tests of the config system: ``_base_`` inheritance, overrides, validation messages, hashing, dumping."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import textwrap
from pathlib import Path
from typing import Annotated, Literal, Optional, Union

import pydantic
import pytest

from amateur_drawings.config import (
    RESOLVED_FILE_NAME,
    ConfigError,
    StrictModel,
    apply_overrides,
    canonical_json,
    dump_resolved,
    load_config,
    load_yaml_tree,
    merge_trees,
    parse_override,
    validate,
)

# --- Tiny models ---------------------------------------------------------------------------------------------


class Train(StrictModel):
    lr: float = 0.1
    epochs: int = 1


class Data(StrictModel):
    sizes: tuple[int, ...] = (1,)
    root: str = "data"


class ResNet(StrictModel):
    kind: Literal["resnet"] = "resnet"
    depth: int = 18


class ViT(StrictModel):
    kind: Literal["vit"] = "vit"
    patch_size_px: int = 16


class Head(StrictModel):
    name: str
    channels: int = 8


class Root(StrictModel):
    name: str = "run"
    train: Train = Train()
    data: Data = Data()
    backbone: Annotated[Union[ResNet, ViT], pydantic.Field(discriminator="kind")] = ResNet()
    heads: tuple[Head, ...] = ()
    named: dict[str, Train] = {}
    extra: Optional[Train] = None


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


# --- _base_ inheritance --------------------------------------------------------------------------------------


def test_single_base_is_deep_merged_under_the_file(tmp_path):
    write(tmp_path, "base.yaml", "train: {lr: 0.1, epochs: 5}\ndata: {root: r}\n")
    path = write(tmp_path, "exp.yaml", "_base_: base.yaml\ntrain: {lr: 0.5}\n")
    assert load_yaml_tree(path) == {"train": {"lr": 0.5, "epochs": 5}, "data": {"root": "r"}}


def test_list_of_bases_merged_in_order_then_the_file(tmp_path):
    write(tmp_path, "one.yaml", "a: 1\nb: 1\nc: 1\n")
    write(tmp_path, "two.yaml", "b: 2\nc: 2\n")
    path = write(tmp_path, "exp.yaml", "_base_: [one.yaml, two.yaml]\nc: 3\n")
    assert load_yaml_tree(path) == {"a": 1, "b": 2, "c": 3}


def test_bases_nest_three_levels_with_paths_relative_to_each_file(tmp_path):
    write(tmp_path, "_base_/root.yaml", "train: {lr: 0.1, epochs: 1}\nname: root\n")
    write(tmp_path, "_base_/models/mid.yaml", "_base_: ../root.yaml\ntrain: {epochs: 2}\nname: mid\n")
    path = write(tmp_path, "experiments/exp.yaml", "_base_: ../_base_/models/mid.yaml\nname: exp\n")
    resolved = load_config(path, Root)
    assert resolved.model.train == Train(lr=0.1, epochs=2)
    assert resolved.model.name == "exp"
    assert [p.name for p in resolved.sources] == ["root.yaml", "mid.yaml", "exp.yaml"]


def test_a_base_resolves_its_own_bases_before_being_merged(tmp_path):
    # exp: [first, second]; second inherits zero. zero must not override first: second (with zero) goes on top.
    write(tmp_path, "zero.yaml", "a: zero\nb: zero\n")
    write(tmp_path, "first.yaml", "a: first\n")
    write(tmp_path, "second.yaml", "_base_: zero.yaml\nb: second\n")
    path = write(tmp_path, "exp.yaml", "_base_: [first.yaml, second.yaml]\n")
    assert load_yaml_tree(path) == {"a": "zero", "b": "second"}


def test_lists_replace_rather_than_concatenate(tmp_path):
    write(tmp_path, "base.yaml", "data: {sizes: [1, 2, 3]}\n")
    path = write(tmp_path, "exp.yaml", "_base_: base.yaml\ndata: {sizes: [9]}\n")
    assert load_yaml_tree(path) == {"data": {"sizes": [9]}}


def test_delete_replaces_the_inherited_mapping(tmp_path):
    write(tmp_path, "base.yaml", "train: {lr: 0.1, epochs: 5}\ndata: {root: r}\n")
    path = write(tmp_path, "exp.yaml", "_base_: base.yaml\ntrain: {_delete_: true, lr: 0.5}\n")
    assert load_yaml_tree(path) == {"train": {"lr": 0.5}, "data": {"root": "r"}}


def test_delete_false_merges_and_markers_never_reach_the_tree(tmp_path):
    write(tmp_path, "base.yaml", "train: {lr: 0.1, epochs: 5}\n")
    text = "_base_: base.yaml\ntrain: {_delete_: false, lr: 0.5}\nnew: {_delete_: true, x: 1}\n"
    path = write(tmp_path, "exp.yaml", text)
    assert load_yaml_tree(path) == {"train": {"lr": 0.5, "epochs": 5}, "new": {"x": 1}}


def test_delete_at_the_top_of_a_file_drops_its_bases(tmp_path):
    write(tmp_path, "base.yaml", "a: 1\n")
    path = write(tmp_path, "exp.yaml", "_base_: base.yaml\n_delete_: true\nb: 2\n")
    assert load_yaml_tree(path) == {"b": 2}


def test_a_base_inside_a_mapping_is_that_mappings_base_under_its_own_keys(tmp_path):
    # mmdetection's model fragments: one file per model, named where a config puts its model
    write(tmp_path, "_base_/models/small.yaml", "kind: resnet\ndepth: 18\n")
    write(tmp_path, "_base_/schedule.yaml", "train: {lr: 0.1, epochs: 5}\nbackbone: {kind: resnet, depth: 101}\n")
    path = write(tmp_path, "configs/exp.yaml", "_base_: ../_base_/schedule.yaml\n"
                 "backbone: {_base_: ../_base_/models/small.yaml, depth: 34}\ntrain: {lr: 0.5}\n")
    resolved = load_config(path, Root)
    assert resolved.model.backbone == ResNet(kind="resnet", depth=34) and resolved.model.train == Train(lr=0.5, epochs=5)
    assert [p.name for p in resolved.sources] == ["schedule.yaml", "small.yaml", "exp.yaml"]
    # the fragment's keys cite the fragment in errors; its own _base_ chain resolves relative to it
    write(tmp_path, "_base_/models/bad.yaml", "_base_: small.yaml\ndepth: deep\n")
    bad = write(tmp_path, "configs/bad.yaml", "backbone: {_base_: ../_base_/models/bad.yaml}\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: backbone\.depth: "):
        load_config(bad, Root)
    assert load_yaml_tree(bad) == {"backbone": {"kind": "resnet", "depth": "deep"}}


def test_delete_beside_a_nested_base_drops_the_files_bases_not_the_fragment(tmp_path):
    write(tmp_path, "fragment.yaml", "lr: 0.3\n")
    write(tmp_path, "base.yaml", "train: {lr: 0.1, epochs: 5}\n")
    path = write(tmp_path, "exp.yaml", "_base_: base.yaml\ntrain: {_delete_: true, _base_: fragment.yaml}\n")
    assert load_yaml_tree(path) == {"train": {"lr": 0.3}}
    deeper = write(tmp_path, "deeper.yaml",
                   "_base_: base.yaml\ntrain: {_delete_: true, inner: {_base_: fragment.yaml}}\n")
    assert load_yaml_tree(deeper) == {"train": {"inner": {"lr": 0.3}}}


def test_a_nested_base_that_includes_its_file_is_a_cycle(tmp_path):
    path = write(tmp_path, "exp.yaml", "train: {_base_: exp.yaml}\n")
    with pytest.raises(ConfigError, match="_base_ cycle"):
        load_yaml_tree(path)
    missing = write(tmp_path, "missing.yaml", "train: {_base_: nowhere.yaml}\n")
    with pytest.raises(ConfigError, match=r"missing\.yaml: train: _base_ 'nowhere\.yaml' not found"):
        load_yaml_tree(missing)


def test_the_same_base_twice_is_not_a_cycle(tmp_path):
    write(tmp_path, "common.yaml", "a: 1\n")
    write(tmp_path, "left.yaml", "_base_: common.yaml\nb: 1\n")
    write(tmp_path, "right.yaml", "_base_: common.yaml\nc: 1\n")
    path = write(tmp_path, "exp.yaml", "_base_: [left.yaml, right.yaml]\n")
    assert load_yaml_tree(path) == {"a": 1, "b": 1, "c": 1}


def test_cycle_is_an_error_naming_the_chain(tmp_path):
    write(tmp_path, "a.yaml", "_base_: b.yaml\n")
    write(tmp_path, "b.yaml", "_base_: c.yaml\n")
    write(tmp_path, "c.yaml", "_base_: a.yaml\n")
    with pytest.raises(ConfigError, match=r"cycle: .*a\.yaml -> .*b\.yaml -> .*c\.yaml -> .*a\.yaml"):
        load_yaml_tree(tmp_path / "a.yaml")


def test_file_that_is_its_own_base_is_a_cycle(tmp_path):
    path = write(tmp_path, "self.yaml", "_base_: ./self.yaml\n")
    with pytest.raises(ConfigError, match="cycle"):
        load_yaml_tree(path)


def test_missing_base_names_the_including_file_and_the_base(tmp_path):
    path = write(tmp_path, "exp.yaml", "_base_: [nowhere.yaml]\n")
    with pytest.raises(ConfigError, match=r"exp\.yaml: _base_ 'nowhere\.yaml' not found"):
        load_yaml_tree(path)


def test_missing_top_file_is_named(tmp_path):
    with pytest.raises(ConfigError, match=r"absent\.yaml: config file not found"):
        load_yaml_tree(tmp_path / "absent.yaml")


def test_yaml_syntax_error_names_the_file_and_line(tmp_path):
    write(tmp_path, "base.yaml", "train:\n  lr: 0.1\n  epochs: [1, 2\nname: x\n")
    path = write(tmp_path, "exp.yaml", "_base_: base.yaml\n")
    with pytest.raises(ConfigError, match=r"base\.yaml: line 4, column \d+: YAML syntax error"):
        load_yaml_tree(path)


def test_duplicate_key_is_an_error_with_its_line(tmp_path):
    path = write(tmp_path, "exp.yaml", "train: {lr: 0.1}\nname: a\ntrain: {epochs: 2}\n")
    with pytest.raises(ConfigError, match=r"exp\.yaml: line 3, .*duplicate key 'train'"):
        load_yaml_tree(path)


@pytest.mark.parametrize("text", ["- a\n- b\n", "just a string\n", "3\n"])
def test_top_level_must_be_a_mapping(tmp_path, text):
    path = write(tmp_path, "exp.yaml", text)
    with pytest.raises(ConfigError, match=r"exp\.yaml: the top level must be a mapping"):
        load_yaml_tree(path)


def test_empty_file_is_an_empty_config(tmp_path):
    assert load_yaml_tree(write(tmp_path, "empty.yaml", "# nothing yet\n")) == {}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("_base_: 3\n", "_base_ must be a path or a list of paths"),
        ("train:\n  _base_: 3\n", r"train: _base_ must be a path or a list of paths"),
        ("heads: [{_base_: x.yaml}]\n", r"heads\[0\]\._base_: '_base_' names config files; it is only allowed in a"),
        ("train: {_delete_: yes}\n", r"train\._delete_: '_delete_' must be true or false"),
        ("heads: [{_delete_: true}]\n", r"heads\[0\]\._delete_: '_delete_' has no effect inside a list"),
        ("1: one\n", r"key 1 is not a string"),
        ("when: !!binary aGVsbG8=\n", r"when: b'hello' is not a plain value"),
        ("limit: .inf\n", r"limit: inf is not a plain value"),
    ],
)
def test_malformed_trees_are_errors_naming_file_and_key(tmp_path, text, message):
    path = write(tmp_path, "exp.yaml", text)
    with pytest.raises(ConfigError, match=r"exp\.yaml: .*" + message):
        load_yaml_tree(path)


def test_yaml_dialect_gives_plain_json_values(tmp_path):
    path = write(tmp_path, "exp.yaml", "lr: 1e-4\nbig: 1.5E+3\nflag: yes\non: true\nday: 2024-01-31\nn: ~\n")
    expected = {"lr": 1e-4, "big": 1500.0, "flag": "yes", "on": True, "day": "2024-01-31", "n": None}
    assert load_yaml_tree(path) == expected


def test_merge_trees_does_not_modify_its_inputs():
    base = {"train": {"lr": 0.1, "epochs": 5}, "sizes": [1, 2]}
    update = {"train": {"lr": 0.5}}
    merged = merge_trees(base, update)
    merged["train"]["epochs"] = 99
    merged["sizes"].append(3)
    assert base == {"train": {"lr": 0.1, "epochs": 5}, "sizes": [1, 2]}
    assert update == {"train": {"lr": 0.5}}


# --- Overrides -----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("override", "value"),
    [
        ("train.lr=0.01", 0.01),
        ("train.lr=1e-4", 1e-4),
        ("train.lr=-3", -3),
        ("train.lr=true", True),
        ("train.lr=null", None),
        ("train.lr=", None),
        ("train.lr=[10,100]", [10, 100]),
        ("train.lr=[a, 'b c']", ["a", "b c"]),
        ("train.lr={x: 1, y: [2]}", {"x": 1, "y": [2]}),
        ("train.lr=foo", "foo"),
        ("train.lr='quoted'", "quoted"),
        ("train.lr='1'", "1"),
        ('train.lr="null"', "null"),
        ("train.lr=yes", "yes"),
        ("train.lr=a=b", "a=b"),
        (" train.lr = 0.5 ", 0.5),
    ],
)
def test_override_values_are_parsed_as_yaml(override, value):
    assert parse_override(override) == (("train", "lr"), value)
    tree = apply_overrides({"train": {"epochs": 3}}, [override])
    assert tree == {"train": {"epochs": 3, "lr": value}}
    assert type(tree["train"]["lr"]) is type(value)


def test_overrides_create_nested_mappings_apply_in_order_and_do_not_mutate_input():
    tree = {"train": {"lr": 0.1}, "data": {"sizes": [1]}}
    result = apply_overrides(tree, ["a.b.c=1", "data.sizes=[10,100]", "name=foo", "a.b.c=2", "train.lr=null"])
    assert result == {"train": {"lr": None}, "data": {"sizes": [10, 100]}, "name": "foo", "a": {"b": {"c": 2}}}
    assert tree == {"train": {"lr": 0.1}, "data": {"sizes": [1]}}
    result["data"]["sizes"].append(5)
    assert tree["data"]["sizes"] == [1]


def test_mapping_override_merges_unless_it_says_delete():
    tree = {"train": {"lr": 0.1, "epochs": 5}}
    assert apply_overrides(tree, ["train={lr: 0.5}"]) == {"train": {"lr": 0.5, "epochs": 5}}
    assert apply_overrides(tree, ["train={_delete_: true, lr: 0.5}"]) == {"train": {"lr": 0.5}}


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("train.lr", "expected KEY=VALUE"),
        ("=3", "expected KEY=VALUE"),
        ("  =3", "expected KEY=VALUE"),
        ("train..lr=3", "empty part"),
        (".lr=3", "empty part"),
        ("data.sizes[0]=3", "set the whole list"),
        ("_base_=x.yaml", "cannot be override keys"),
        ("train.lr=[1, 2", "YAML syntax error"),
        ("name=@x", "YAML syntax error"),
    ],
)
def test_bad_override_is_an_error_naming_it(override, message):
    with pytest.raises(ConfigError, match=rf"override '{re.escape(override)}': .*{message}"):
        apply_overrides({}, [override])


def test_overrides_must_be_a_list_not_one_string():
    with pytest.raises(TypeError):
        apply_overrides({}, "train.lr=0.1")


# --- Validation messages -------------------------------------------------------------------------------------


def problems(excinfo) -> str:
    return str(excinfo.value)


def test_unknown_top_level_key_suggests_the_field():
    with pytest.raises(ConfigError) as excinfo:
        validate({"nmae": "x"}, Root, source="exp.yaml")
    assert problems(excinfo) == "exp.yaml: nmae: unknown key (did you mean 'name'?)"


def test_unknown_nested_keys_suggest_fields_at_their_own_level():
    tree = {
        "train": {"lrr": 0.1},
        "heads": [{"name": "a"}, {"name": "b", "chanels": 3}],
        "named": {"fast": {"epoch": 2}},
        "extra": {"lr_": 1.0},
        "backbone": {"kind": "vit", "patch_size": 8},
    }
    with pytest.raises(ConfigError) as excinfo:
        validate(tree, Root, source="exp.yaml")
    text = problems(excinfo)
    assert text.startswith("5 config problems:\n")
    assert "exp.yaml: train.lrr: unknown key (did you mean 'lr'?)" in text
    assert "exp.yaml: heads[1].chanels: unknown key (did you mean 'channels'?)" in text
    assert "exp.yaml: named.fast.epoch: unknown key (did you mean 'epochs'?)" in text
    assert "exp.yaml: extra.lr_: unknown key (did you mean 'lr'?)" in text
    # The discriminated union's tag ('vit') is not part of the path, and the suggestion comes from ViT.
    assert "exp.yaml: backbone.patch_size: unknown key (did you mean 'patch_size_px'?)" in text


def test_unknown_key_without_a_close_match_lists_the_known_keys():
    with pytest.raises(ConfigError, match=r"train\.zzz: unknown key \(known keys: lr, epochs\)"):
        validate({"train": {"zzz": 1}}, Root)


def test_wrong_types_and_missing_keys_name_the_dotted_path():
    tree = {"data": {"sizes": [1, "many"]}, "train": {"lr": "fast"}, "heads": [{"channels": 2}]}
    with pytest.raises(ConfigError) as excinfo:
        validate(tree, Root, source="exp.yaml")
    text = problems(excinfo)
    assert "exp.yaml: data.sizes[1]: Input should be a valid integer" in text
    assert "(got 'many')" in text
    assert "exp.yaml: train.lr: Input should be a valid number" in text
    assert "exp.yaml: heads[0].name: required key is missing" in text


def test_bad_discriminator_is_reported_gracefully():
    with pytest.raises(ConfigError, match=r"^backbone: .*'cnn'.*'resnet', 'vit'"):
        validate({"backbone": {"kind": "cnn"}}, Root)


def test_plain_union_names_the_member_tried():
    class Plain(StrictModel):
        backbone: Union[ResNet, ViT] = ResNet()

    with pytest.raises(ConfigError) as excinfo:
        validate({"backbone": {"depht": 3}}, Plain)
    assert "backbone.depht: unknown key (did you mean 'depth'?) (as ResNet)" in problems(excinfo)


def test_errors_name_the_file_or_override_each_key_came_from(tmp_path):
    write(tmp_path, "base.yaml", "train: {lrr: 0.1}\n")
    path = write(tmp_path, "exp.yaml", "_base_: base.yaml\ndata: {sizse: [1]}\n")
    with pytest.raises(ConfigError) as excinfo:
        load_config(path, Root, overrides=["named.x.epochs=many"])
    text = problems(excinfo)
    assert f"{tmp_path / 'base.yaml'}: train.lrr: unknown key (did you mean 'lr'?)" in text
    assert f"{tmp_path / 'exp.yaml'}: data.sizse: unknown key (did you mean 'sizes'?)" in text
    assert "override 'named.x.epochs=many': named.x.epochs: Input should be a valid integer" in text


def test_a_deleted_subtree_no_longer_blames_its_old_file(tmp_path):
    write(tmp_path, "base.yaml", "train: {lr: 0.1}\n")
    path = write(tmp_path, "exp.yaml", "_base_: base.yaml\ntrain: {_delete_: true, lrr: 0.2}\n")
    with pytest.raises(ConfigError, match=r"^\S*exp\.yaml: train\.lrr: unknown key"):
        load_config(path, Root)


def test_a_key_removed_by_delete_is_blamed_on_the_file_that_removed_it(tmp_path):
    class WithHead(StrictModel):
        head: Head = Head(name="h")

    write(tmp_path, "base.yaml", "head: {name: a, channels: 2}\n")
    path = write(tmp_path, "exp.yaml", "_base_: base.yaml\nhead: {_delete_: true, channels: 3}\n")
    with pytest.raises(ConfigError, match=r"^\S*exp\.yaml: head\.name: required key is missing$"):
        load_config(path, WithHead)


def test_reserved_keys_never_reach_the_model():
    model = validate({"train": {"_delete_": True, "lr": 0.5}}, Root)
    assert model.train == Train(lr=0.5)
    with pytest.raises(ConfigError, match="only allowed in a config file"):
        validate({"_base_": "x.yaml"}, Root)


def test_models_are_frozen():
    resolved = load_config(None, Root, overrides=["train.lr=0.5"])
    with pytest.raises(pydantic.ValidationError, match="frozen"):
        resolved.model.train.lr = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        resolved.sha256 = "0" * 64
    resolved.tree["train"]["lr"] = 2.0  # a copy: the resolved config itself does not change
    assert resolved.tree["train"]["lr"] == 0.5


# --- load_config, hashing, dumping ---------------------------------------------------------------------------


def test_load_config_layers_defaults_file_then_overrides(tmp_path):
    path = write(tmp_path, "exp.yaml", "train: {epochs: 4}\nname: from-file\n")
    defaults = {"train": {"lr": 0.3, "epochs": 2}, "name": "default"}
    resolved = load_config(path, Root, overrides=["name=from-override"], defaults=defaults)
    assert resolved.model.train == Train(lr=0.3, epochs=4)
    assert resolved.model.name == "from-override"
    assert resolved.sources == (path.resolve(),)
    assert resolved.overrides == ("name=from-override",)


def test_load_config_without_a_file_uses_defaults_and_model_defaults():
    resolved = load_config(None, Root, defaults={"name": "d"})
    assert resolved.model == Root(name="d")
    assert resolved.sources == ()
    assert resolved.tree["train"] == {"lr": 0.1, "epochs": 1}  # the tree holds every default


def test_hash_is_the_documented_canonical_json_sha256():
    resolved = load_config(None, Root)
    expected = json.dumps(resolved.tree, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    assert canonical_json(resolved.tree) == expected
    assert resolved.sha256 == hashlib.sha256(expected.encode("utf-8")).hexdigest()


def test_a_default_json_cannot_hold_is_an_error_not_a_bad_hash():
    class Unbounded(StrictModel):
        limit: float = float("inf")

    with pytest.raises(ConfigError, match="not plain JSON"):
        load_config(None, Unbounded)


def test_hash_ignores_key_order_and_changes_with_any_value(tmp_path):
    one = write(tmp_path, "one.yaml", "name: x\ntrain: {lr: 0.5, epochs: 2}\nnamed: {a: {lr: 1.0}, b: {}}\n")
    two = write(tmp_path, "two.yaml", "named: {b: {}, a: {lr: 1.0}}\ntrain: {epochs: 2, lr: 0.5}\nname: x\n")
    assert load_config(one, Root).sha256 == load_config(two, Root).sha256
    assert load_config(one, Root).sha256 != load_config(one, Root, overrides=["train.lr=0.25"]).sha256
    assert load_config(one, Root).sha256 != load_config(one, Root, overrides=["named.a.epochs=2"]).sha256


def test_dump_and_reload_gives_the_same_model_and_hash(tmp_path):
    write(tmp_path, "base.yaml", "data: {sizes: [10, 100], root: 'yes'}\nbackbone: {kind: vit}\n")
    text = "_base_: base.yaml\nheads: [{name: '1e-4'}, {name: '2024-01-31', channels: 3}]\n"
    path = write(tmp_path, "exp.yaml", text)
    resolved = load_config(path, Root, overrides=["extra=null", "train.lr=1e-7", "named.fast={epochs: 9}"])

    dumped = dump_resolved(resolved, tmp_path / "work")
    assert dumped == tmp_path / "work" / RESOLVED_FILE_NAME
    assert [p.name for p in dumped.parent.iterdir()] == [RESOLVED_FILE_NAME]  # no temporary file left behind
    text = dumped.read_text(encoding="utf-8")
    assert f"# sha256: {resolved.sha256}" in text
    assert f"# source: {path.resolve()}" in text
    assert "# override: 'train.lr=1e-7'" in text

    again = load_config(dumped, Root)
    assert again.model == resolved.model
    assert again.sha256 == resolved.sha256
    # Strings that look like other YAML types stay strings through the dump.
    names = (again.model.heads[0].name, again.model.heads[1].name, again.model.data.root)
    assert names == ("1e-4", "2024-01-31", "yes")
