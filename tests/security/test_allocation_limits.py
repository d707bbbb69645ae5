"""Issue 21, memory blow-ups and tracebacks: sizes, frame counts and joints x frames products from small files
asked for gigabytes (CVAT / Label Studio 1e5 sizes 9.3 GiB, a scene's WINDOW_DIMENSIONS 37 GiB a frame,
FRAME_TIME 1e-9 with an MP4 193 GiB, a 2,000-joint x 8,000-frame BVH over 3 GiB), and bad animate options and BVH
values gave tracebacks or were silently changed. Each is now refused before allocating, in one line naming the
field and the limit (``amateur_drawings/safety/limits.py``)."""

from __future__ import annotations

import pytest

from amateur_drawings.cli.main import main
from isolated_run import assert_one_line_error, run_cli

SCENE = """scene:
  ANIMATED_CHARACTERS:
    - character_cfg: examples/characters/char1/char_cfg.yaml
      motion_cfg: examples/config/motion/zombie.yaml
      retarget_cfg: examples/config/retarget/fair1_spf.yaml
view:
  WINDOW_DIMENSIONS: {window}
controller:
  MODE: video_render
  OUTPUT_VIDEO_PATH: ./video.mp4
  {controller}
"""


def test_cvat_mask_of_1e5_by_1e5_is_refused(import_cvat):
    result = import_cvat('<image id="0" name="a.png" width="20" height="20">'
                         '<box label="human figure" xtl="0" ytl="0" xbr="10" ybr="10" group_id="1"/>'
                         '<mask label="human figure" rle="0, 10000000000" left="0" top="0" width="100000" '
                         'height="100000" group_id="1"/></image>', "big.xml")
    assert_one_line_error(result, "big.xml", "<mask>", "leaves the 20x20 image")


def test_scene_window_of_1e5_by_1e5_is_refused(tmp_path):
    (tmp_path / "scene.yaml").write_text(SCENE.format(window="[100000, 100000]", controller=""))
    result = run_cli(["animate", "--scene", "scene.yaml", "--out", "x.mp4"], tmp_path)
    assert_one_line_error(result, "scene.yaml", "WINDOW_DIMENSIONS")
    (tmp_path / "scene.yaml").write_text(SCENE.format(window="[30000, 30000]", controller=""))
    result = run_cli(["animate", "--scene", "scene.yaml", "--out", "x.mp4"], tmp_path)
    assert_one_line_error(result, "scene.yaml", "WINDOW_DIMENSIONS", "33,554,432")


def test_scene_frame_time_of_a_nanosecond_is_refused(tmp_path):
    (tmp_path / "scene.yaml").write_text(SCENE.format(window="[200, 200]", controller="FRAME_TIME: 1.0e-9"))
    result = run_cli(["animate", "--scene", "scene.yaml", "--out", "x.mp4"], tmp_path)
    assert_one_line_error(result, "scene.yaml", "controller.FRAME_TIME", "1000")


def _bvh(joints: str, channels: int, frames: int, frame_time: str = "0.04", offset: str = "0 0 0") -> str:
    row = " ".join(["0"] * channels) + "\n"
    names = " ".join(["Xrotation", "Yrotation", "Zrotation"][:channels])
    return (f"HIERARCHY\nROOT Hips\n{{\nOFFSET {offset}\nCHANNELS {channels} {names}\n{joints}}}\nMOTION\n"
            f"Frames: {frames}\nFrame Time: {frame_time}\n" + row * frames)


def test_bvh_of_2000_joints_by_8000_frames_is_refused(tmp_path):
    joints = "".join(f"JOINT j{k}\n{{\nOFFSET 0 1 0\n}}\n" for k in range(2000))
    (tmp_path / "big.bvh").write_text(_bvh(joints, 3, 8000))
    result = run_cli(["animate", "--character", "char1", "--motion", "big.bvh", "--out", "x.gif"], tmp_path)
    assert_one_line_error(result, "big.bvh", "joint-frames", "1,048,576")


def test_bvh_file_above_the_byte_limit_is_refused_before_it_is_read(tmp_path, capsys):
    """A BVH within the joint and frame limits but longer than ``MAX_BVH_FILE_BYTES`` (here a sparse tail after a
    valid clip: the size is checked from the file before a byte is read) is one line naming the file and the limit."""
    import os

    from amateur_drawings.safety.limits import MAX_BVH_FILE_BYTES

    path = tmp_path / "long.bvh"
    path.write_text(_bvh("", 3, 2))
    os.truncate(path, MAX_BVH_FILE_BYTES + 1)
    code = main(["animate", "--character", "char1", "--motion", str(path), "--out", str(tmp_path / "x.gif"),
                 "--max-frames", "2"])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and err.startswith(f"error: {path}: BVH file of 134,217,729 bytes "
                                                                 f"is above the limit of 134,217,728 bytes"), err
    assert not (tmp_path / "x.gif").exists()


@pytest.mark.parametrize("name, text, fragment", [
    ("nan_offset", _bvh("", 3, 2, offset="nan 0 0"), "OFFSET of Hips must be a finite number"),
    ("inf_frame_time", _bvh("", 3, 2, frame_time="inf"), "Frame Time must be positive and finite"),
    ("deep", _bvh("".join(f"JOINT j{k}\n{{\nOFFSET 0 1 0\n" for k in range(3000)) + "}\n" * 3000, 3, 2),
     "more than 256 joints deep"),
])
def test_bvh_values_give_one_line_errors(tmp_path, capsys, name, text, fragment):
    (tmp_path / f"{name}.bvh").write_text(text)
    code = main(["animate", "--character", "char1", "--motion", str(tmp_path / f"{name}.bvh"), "--out",
                 str(tmp_path / "x.gif"), "--max-frames", "2"])
    err = capsys.readouterr().err
    assert code == 1 and err.startswith("error: ") and f"{name}.bvh" in err and fragment in err, err


@pytest.mark.parametrize("option, value, fragment", [
    ("--max-size", "0", "--max-size"), ("--max-size", "-5", "--max-size"), ("--max-size", "70000", "65,535"),
    ("--fps", "0", "--fps"), ("--fps", "nan", "--fps"), ("--fps", "inf", "--fps"), ("--fps", "1e-9", "--fps"),
    ("--fps", "-3", "--fps"), ("--max-frames", "0", "--max-frames"),
])
def test_animate_options_give_one_line_errors(tmp_path, capsys, option, value, fragment):
    extra = [] if option == "--max-frames" else ["--max-frames", "2"]
    code = main(["animate", "--character", "char1", "--out", str(tmp_path / "x.gif"), option, value, *extra])
    err = capsys.readouterr().err
    assert code == 1 and err.startswith("error: ") and fragment in err, err
    assert not (tmp_path / "x.gif").exists()


def test_a_character_of_3000_joints_is_refused_at_once(tmp_path, capsys):
    """Not in the issue: a char_cfg.yaml listing 3,000 joints children first took 23 s to order (quadratic), then
    printed every joint name in one 30 kB error line."""
    import shutil

    import yaml

    from amateur_drawings.cli.main import format_error
    from amateur_drawings.errors import AmateurDrawingsError
    from amateur_drawings.sample_data import CHARACTERS_DIR

    folder = tmp_path / "char"
    shutil.copytree(CHARACTERS_DIR / "char2", folder)
    tree = yaml.safe_load((folder / "char_cfg.yaml").read_text())
    chain = [{"name": "root", "parent": None, "loc": [10, 10]}] + [
        {"name": f"j{k}", "parent": "root" if k == 0 else f"j{k - 1}", "loc": [10, 10]} for k in range(3000)]
    tree["skeleton"] = chain[::-1]
    (folder / "char_cfg.yaml").write_text(yaml.safe_dump(tree))
    code = main(["animate", "--character", str(folder), "--out", str(tmp_path / "x.gif"), "--max-frames", "2"])
    err = capsys.readouterr().err
    assert code == 1 and "char_cfg.yaml" in err and "3,001 joints" in err and "1,024" in err, err[:500]
    long = format_error(AmateurDrawingsError("x.bvh: joints " + ", ".join(f"j{k}" for k in range(5000))))
    assert len(long) < 2100 and "more characters" in long


def test_cvat_xml_entity_expansion_is_refused(tmp_path):
    """A billion-laughs DTD (10^9 copies of a 3-letter entity in a 1-KB file) is refused by expat's amplification
    limit, in one line naming the file, before anything grows."""
    entities = ['<!ENTITY e0 "lol">'] + [f'<!ENTITY e{n} "{f"&e{n - 1};" * 10}">' for n in range(1, 10)]
    (tmp_path / "laughs.xml").write_text(f'<?xml version="1.0"?><!DOCTYPE annotations [{"".join(entities)}]>'
                                         '<annotations><image id="0" name="&e9;" width="2" height="2"/></annotations>')
    result = run_cli(["annotate", "laughs.xml", "--import", "cvat", "--out", "out.json"], tmp_path)
    assert_one_line_error(result, "laughs.xml", "amplification")
    assert not (tmp_path / "out.json").exists()


def _sparse(path, size):
    """A file of ``size`` bytes that takes no disk (a hole): its size is all a reader may look at."""
    with open(path, "wb") as handle:
        handle.truncate(size)
    return path


@pytest.mark.parametrize("name, args, what", [
    ("tasks.json", ["annotate", "{big}", "--import", "labelstudio", "--out", "{tmp}/out.json"], "Label Studio JSON"),
    ("ann.xml", ["annotate", "{big}", "--import", "cvat", "--out", "{tmp}/out.json"], "CVAT XML"),
    ("results.json", ["eval", "map", "{ann}", "--results", "{big}", "--iou-types", "bbox"], "results file"),
    ("ids.json", ["data", "split", "{ann}", "--out", "{tmp}/splits", "--clean-ids", "{big}"], "image ids"),
    ("config.yaml", ["train", "{big}"], "config file"),
], ids=["labelstudio", "cvat", "results", "ids", "yaml"])
def test_a_json_or_xml_file_above_the_byte_limit_is_refused_unread(tmp_path, coco_with_images, capsys, name, args,
                                                                   what):
    """Files read whole go through one bounded reader (``util.fileio.read_bounded_bytes``): a 2^28 + 1 byte file is
    refused from its size, in one line naming it and the limit, before a byte is read into memory."""
    from amateur_drawings.safety.limits import MAX_JSON_FILE_BYTES

    big = _sparse(tmp_path / name, MAX_JSON_FILE_BYTES + 1)
    assert main([a.format(big=big, tmp=tmp_path, ann=tmp_path / "ann.json") for a in args]) == 1
    err = capsys.readouterr().err
    assert f"{big}: {what} of {MAX_JSON_FILE_BYTES + 1:,} bytes is above the limit of {MAX_JSON_FILE_BYTES:,}" \
        in err and err.count("error:") == 1, err


def test_the_bounded_reader_stops_a_file_that_is_longer_than_its_size(tmp_path):
    """A device or a growing file reports a size it does not keep to: the reader still stops at the limit."""
    from amateur_drawings.errors import AmateurDrawingsError
    from amateur_drawings.util.fileio import read_bounded_bytes, read_json_file

    with pytest.raises(AmateurDrawingsError, match=r"^/dev/zero: stream is above the limit of 4,096 bytes$"):
        read_bounded_bytes("/dev/zero", "stream", limit=4096)
    (tmp_path / "ok.json").write_text('{"a": [1, 2]}')
    assert read_json_file(tmp_path / "ok.json", limit=13) == {"a": [1, 2]}
    with pytest.raises(AmateurDrawingsError, match=r"ok\.json: JSON file of 13 bytes is above the limit of 12 bytes"):
        read_json_file(tmp_path / "ok.json", limit=12)
    (tmp_path / "bad.json").write_bytes(b'{"a": "\xff"}')
    with pytest.raises(AmateurDrawingsError, match=r"bad\.json: cannot read JSON file: not UTF-8 text"):
        read_json_file(tmp_path / "bad.json")


def test_coco_reader_bounds_one_value_by_the_same_limit(tmp_path, monkeypatch):
    """The streaming COCO reader never holds the file, but one value longer than ``MAX_JSON_FILE_BYTES`` (here made
    small) would grow its window without end: refused, naming the file."""
    import amateur_drawings.coco.io as coco_io
    from amateur_drawings.errors import AnnotationError

    monkeypatch.setattr(coco_io, "BLOCK_CHARS", 1 << 12)
    monkeypatch.setattr(coco_io, "MAX_JSON_FILE_BYTES", 1 << 15)
    (tmp_path / "long.json").write_text('{"info": {"description": "' + "x" * (1 << 16) + '"}, "images": []}')
    with pytest.raises(AnnotationError, match=r"long\.json: invalid JSON: one value runs past 32,768 characters"):
        coco_io.load_coco(tmp_path / "long.json")


@pytest.mark.parametrize("args", [["data", "validate", "{f}", "--report", "{tmp}/report.json"],
                                  ["annotate", "{f}", "--import", "labelstudio", "--out", "{tmp}/out.json"]],
                         ids=["coco", "labelstudio"])
def test_a_number_of_5000_digits_is_a_one_line_error(tmp_path, capsys, args):
    """Python's ``int`` refuses to convert more than 4,300 digits with a ``ValueError`` that is not a
    ``JSONDecodeError``: it was a traceback (found by the Label Studio fuzz target reading files)."""
    path = tmp_path / "big.json"
    path.write_text('{"images": [{"id": ' + "9" * 5000 + ', "file_name": "a.png", "width": 10, "height": 10}], '
                    '"annotations": [], "categories": []}')
    assert main([a.format(f=path, tmp=tmp_path) for a in args]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"error: {path}: ") and "4300 digits" in err and err.count("\n") == 1, err
