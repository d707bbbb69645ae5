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


@pytest.mark.parametrize("name, args", [
    ("stats.md", ["data", "stats", "{ann}", "--out", "{dir}"]),
    ("index.json", ["data", "split", "{ann}", "--out", "{dir}", "--val-size", "1", "--pool-size", "1",
                    "--sizes", "1"]),
    ("compare.json", ["data", "compare", "{ann}", "{ann}", "--out", "{dir}"]),
    ("summary.json", ["eval", "success", "{ann}", "--images", "{images}", "--detector", "gt", "--pose", "gt",
                      "--out", "{dir}"]),
], ids=["stats", "split", "compare", "eval-success"])
def test_an_output_folder_holding_the_input_under_a_name_it_writes_is_refused(tmp_path, coco_with_images, capsys,
                                                                              name, args):
    """An ``--out`` folder holding the input under a name the command writes there: refused in one line naming the
    option and the file, and the input is left as it was."""
    folder = tmp_path / "out"
    folder.mkdir()
    ann = folder / name
    shutil.move(tmp_path / "ann.json", ann)
    before = ann.read_bytes()
    code = main([a.format(ann=ann, dir=folder, images=tmp_path / "images") for a in args])
    err = capsys.readouterr().err
    assert code == 1 and f"--out {folder}: would write {ann}, which is the input {ann}" in err, err
    assert "never writes over its input" in err and err.count("error:") == 1, err
    assert ann.read_bytes() == before
    assert [p.name for p in folder.iterdir()] == [name]  # refused before the command wrote anything


def test_out_naming_the_input_file_as_its_folder_is_refused(tmp_path, coco_with_images, capsys):
    ann = tmp_path / "ann.json"
    before = ann.read_bytes()
    assert main(["data", "stats", str(ann), "--out", str(ann)]) == 1
    err = capsys.readouterr().err
    assert f"--out {ann}: is the input {ann}" in err, err
    assert ann.read_bytes() == before


def test_segment_polygon_out_over_the_image_is_refused(tmp_path, capsys):
    image = tmp_path / "drawing.png"
    shutil.copy(CHARACTERS_DIR / "char1" / "texture.png", image)
    before = image.read_bytes()
    assert main(["segment", str(image), "--out", str(tmp_path / "mask.png"), "--polygon-out", str(image)]) == 1
    err = capsys.readouterr().err
    assert f"--polygon-out {image}: is the input {image}" in err, err
    assert image.read_bytes() == before


def test_files_read_from_an_input_folder_are_inputs_and_work_files_are_not(tmp_path):
    """Inside ``guard_inputs``, a file read from under an input folder (an image, a YAML or JSON file) may not be
    replaced; one the command did not read, and one in its own work folder, may."""
    from amateur_drawings.errors import OutputError
    from amateur_drawings.images.load import load_image
    from amateur_drawings.util.fileio import (append_jsonl, atomic_write_bytes, guard_inputs, read_json_file,
                                              write_files_together)

    folder = tmp_path / "characters"
    shutil.copytree(CHARACTERS_DIR / "char1", folder / "char1")
    (folder / "extra.json").write_text("{}")
    work = tmp_path / "work"
    work.mkdir()
    (work / "log.jsonl").write_text("{}\n")
    with guard_inputs([folder], [("--out", folder)]):
        load_image(folder / "char1" / "texture.png")
        read_json_file(folder / "extra.json")
        with pytest.raises(OutputError, match=r"^--out .*characters: would write .*texture\.png, which is the input"):
            atomic_write_bytes(folder / "char1" / "texture.png", b"x")
        with pytest.raises(OutputError, match=r"extra\.json, which is the input"):
            append_jsonl(folder / "extra.json", {})
        with pytest.raises(OutputError, match=r"texture\.png, which is the input"):
            write_files_together(folder / "char1", {"new.txt": b"x", "texture.png": b"x"})
        assert not (folder / "char1" / "new.txt").exists()  # refused before anything was written
        atomic_write_bytes(folder / "char1" / "mask.png", (folder / "char1" / "mask.png").read_bytes())  # not read
        append_jsonl(work / "log.jsonl", {})  # a work folder's log: not an input
    atomic_write_bytes(folder / "char1" / "texture.png", (folder / "char1" / "texture.png").read_bytes())  # outside
