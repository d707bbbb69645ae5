"""Issue 21, lost or wrong data: a command wrote over its own input; out-of-frame geometry was silently moved or
accepted; ``filter run`` followed symbolic links out of its images folder (and printed the first bytes of a
system file); a symbolic link loop gave the editor a traceback; an upload named ``bad\\nERROR forged.png`` forged
a log line."""

from __future__ import annotations

import logging
import shutil

import pytest

from amateur_drawings.cli.main import main
from amateur_drawings.sample_data import CHARACTERS_DIR
from isolated_run import assert_one_line_error


@pytest.mark.parametrize("args", [
    ["annotate", "{ann}", "--export", "cvat", "--out", "{ann}"],
    ["annotate", "{ann}", "--export", "labelstudio", "--out", "{link}"],
    ["data", "merge", "{ann}", "{ann}", "--out", "{ann}"],
    ["data", "validate", "{ann}", "--report", "{ann}"],
], ids=["export-cvat", "export-through-a-link", "merge", "validate-report"])
def test_no_command_writes_over_its_input(tmp_path, coco_with_images, capsys, args):
    (tmp_path / "link.json").symlink_to(tmp_path / "ann.json")
    before = (tmp_path / "ann.json").read_bytes()
    code = main([a.format(ann=tmp_path / "ann.json", link=tmp_path / "link.json") for a in args])
    err = capsys.readouterr().err
    assert code == 1 and "never writes over its input" in err, err
    assert (tmp_path / "ann.json").read_bytes() == before


def test_saving_the_character_into_the_photos_folder_is_refused(tmp_path, capsys):
    """``animate DIR/texture.png --save-character DIR`` would replace the photo with its crop: refused before any
    model is loaded (none is needed for the refusal)."""
    folder = tmp_path / "drawing"
    shutil.copytree(CHARACTERS_DIR / "char1", folder)
    before = (folder / "texture.png").read_bytes()
    code = main(["animate", str(folder / "texture.png"), "--save-character", str(folder), "--out",
                 str(tmp_path / "x.gif")])
    err = capsys.readouterr().err
    assert code == 1 and "--save-character" in err and "never writes over its input" in err, err
    assert (folder / "texture.png").read_bytes() == before


def test_cvat_mask_left_of_the_image_is_an_error_not_wrapped_round(import_cvat):
    result = import_cvat('<image id="0" name="a.png" width="10" height="10">'
                         '<box label="human figure" xtl="0" ytl="0" xbr="5" ybr="5" group_id="1"/>'
                         '<mask label="human figure" rle="0, 4" left="-3" top="0" width="2" height="2" group_id="1"/>'
                         '</image>', "left.xml")
    assert_one_line_error(result, "left.xml", "left -3", "leaves the 10x10 image")


def test_joints_far_outside_the_texture_are_refused(tmp_path, capsys):
    folder = tmp_path / "char"
    shutil.copytree(CHARACTERS_DIR / "char2", folder)
    config = (folder / "char_cfg.yaml").read_text()
    import yaml

    tree = yaml.safe_load(config)
    tree["skeleton"][3]["loc"] = [1000000, 5]
    (folder / "char_cfg.yaml").write_text(yaml.safe_dump(tree))
    code = main(["animate", "--character", str(folder), "--out", str(tmp_path / "x.gif"), "--max-frames", "2"])
    err = capsys.readouterr().err
    assert code == 1 and "char_cfg.yaml" in err and tree["skeleton"][3]["name"] in err and "outside" in err, err


def test_image_folders_refuse_links_that_leave_them_and_report_them(tmp_path, caplog):
    from PIL import Image

    from filtering.items import list_items

    images = tmp_path / "images"
    images.mkdir()
    Image.new("RGB", (8, 8)).save(images / "inside.png")
    Image.new("RGB", (8, 8)).save(tmp_path / "outside.png")
    (images / "escape.png").symlink_to(tmp_path / "outside.png")
    (images / "system.png").symlink_to("/etc/passwd")
    (images / "loop.png").symlink_to(images / "loop.png")
    (images / "alias.png").symlink_to(images / "inside.png")  # a link that stays inside is an image like any
    with caplog.at_level(logging.WARNING):
        items = list_items(images)
    assert sorted(item.file_name for item in items) == ["alias.png", "inside.png"]
    log = caplog.text
    assert "'escape.png' is a symbolic link that leaves the images folder" in log
    assert "'system.png' is a symbolic link that leaves" in log and "root:" not in log
    assert "'loop.png' cannot be followed" in log


def test_a_link_loop_in_the_editors_images_folder_is_named(tmp_path, coco_with_images):
    coco = coco_with_images
    name = coco["images"][0]["file_name"]
    (tmp_path / "images" / name).unlink()
    (tmp_path / "images" / name).symlink_to(tmp_path / "images" / name)
    script = f"""
from amateur_drawings.annotate import open_source
source = open_source("ann.json", "images", "out.json")
print(source.item("{coco['images'][0]['id']}")["error"])
"""
    from isolated_run import run_isolated

    result = run_isolated(["-c", script], tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "cannot be followed" in result.stdout, result.stdout


def test_file_names_cannot_forge_log_lines(tmp_path):
    """Every log record is one line: control characters in its arguments are written as escapes."""
    from PIL import Image

    images = tmp_path / "images"
    images.mkdir()
    Image.new("RGB", (8, 8)).save(images / "ok.png")
    (images / "bad\nERROR forged.png").symlink_to("/etc/hostname")
    script = """
import argparse, logging
from amateur_drawings.cli.main import configure_output
from filtering.items import list_items
configure_output(argparse.Namespace(log_level=None, verbose=False, quiet=False))
list_items("images")
logging.getLogger("amateur_drawings").warning("upload %s and \\x1b[2J", "bad\\nERROR forged.png")
"""
    from isolated_run import run_isolated

    result = run_isolated(["-c", script], tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    lines = result.stderr.splitlines()
    assert lines and not any(line.startswith("ERROR forged") for line in lines), lines
    assert sum("bad\\nERROR forged.png" in line for line in lines) == 2, lines
    assert "\x1b" not in result.stderr
