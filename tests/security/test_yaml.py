"""Issue 21, hangs: a nine-line YAML alias bomb ("billion laughs") hung every YAML reader (project configs, a
character's ``char_cfg.yaml``, the reference's scene, motion and retarget configs, ours), and a recursive anchor
gave a RecursionError traceback. Every reader goes through the one loader (``config.loader.read_yaml_file``),
which refuses both with one line naming the file. Each command runs in a subprocess with a timeout."""

from __future__ import annotations

import shutil

import pytest

from amateur_drawings.sample_data import CHARACTERS_DIR
from isolated_run import TORCH_MEMORY_LIMIT_BYTES, assert_one_line_error, run_cli

BOMB = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n' + "".join(
    f"{chr(98 + i)}: &{chr(98 + i)} [" + ", ".join([f"*{chr(97 + i)}"] * 9) + "]\n" for i in range(8))
RECURSIVE = "width: &w [1, *w]\nheight: 3\nskeleton: []\n"
DEEP = "a: " + "[" * 5000 + "]" * 5000 + "\n"


def _character(tmp_path, config_text: str):
    folder = tmp_path / "char"
    shutil.copytree(CHARACTERS_DIR / "char1", folder)
    (folder / "char_cfg.yaml").write_text(config_text)
    return folder


@pytest.mark.parametrize("text, fragment", [(BOMB, "alias"), (RECURSIVE, "recursive anchor"),
                                            (DEEP, "nested more than")], ids=["bomb", "recursive", "deep"])
def test_char_cfg_yaml(tmp_path, text, fragment):
    folder = _character(tmp_path, text)
    result = run_cli(["animate", "--character", str(folder), "--max-frames", "2", "--out", "x.gif"], tmp_path,
                     timeout_s=90)
    assert_one_line_error(result, "char_cfg.yaml", fragment)


@pytest.mark.parametrize("command", [["synth", "out", "--num", "1", "--config"], ["train"]], ids=["synth", "train"])
def test_project_configs(tmp_path, command):
    (tmp_path / "bomb.yaml").write_text(BOMB)
    result = run_cli([*command, "bomb.yaml"], tmp_path, timeout_s=90, memory_bytes=TORCH_MEMORY_LIMIT_BYTES)
    assert_one_line_error(result, "bomb.yaml", "alias")
    (tmp_path / "recursive.yaml").write_text(RECURSIVE)
    result = run_cli([*command, "recursive.yaml"], tmp_path, timeout_s=90, memory_bytes=TORCH_MEMORY_LIMIT_BYTES)
    assert_one_line_error(result, "recursive.yaml", "recursive anchor")


@pytest.mark.parametrize("option", ["--scene", "--motion", "--retarget"])
def test_reference_and_animation_configs(tmp_path, option):
    (tmp_path / "bomb.yaml").write_text(BOMB)
    args = ["animate", option, "bomb.yaml", "--out", "x.gif", "--max-frames", "2"]
    if option != "--scene":
        args += ["--character", "char1"]
    result = run_cli(args, tmp_path, timeout_s=90)
    assert_one_line_error(result, "bomb.yaml", "alias")


def test_a_few_shared_anchors_still_load(tmp_path):
    from amateur_drawings.config.loader import load_yaml_tree

    (tmp_path / "ok.yaml").write_text("base: &b {x: 1, y: [1, 2]}\nc: *b\nd: *b\n")
    assert load_yaml_tree(tmp_path / "ok.yaml") == {"base": {"x": 1, "y": [1, 2]}, "c": {"x": 1, "y": [1, 2]},
                                                    "d": {"x": 1, "y": [1, 2]}}
