"""Issue 21, crashes: mask run lengths that wrap int64 round to exactly H x W, and recorded image sizes past 2^32
pixels, reached numpy's and pycocotools' C code (segmentation faults from a few hundred bytes). Each case runs in a
subprocess (a crash fails the test, not the test run) under a memory limit."""

from __future__ import annotations

import json

from isolated_run import assert_one_line_error, run_cli, run_isolated

# Four runs of about 2^62: each fits int64, their int64 sum wraps round to exactly 4 = 2 x 2.
WRAPPING_RUNS = [2 ** 62, 2 ** 62, 2 ** 62, 2 ** 62 + 4]
BOX = '<box label="human figure" xtl="0" ytl="0" xbr="2" ybr="2" group_id="1"/>'


def test_cvat_mask_runs_that_wrap_int64_are_refused(tmp_path, import_cvat):
    runs = ", ".join(map(str, WRAPPING_RUNS))
    result = import_cvat(f'<image id="0" name="a.png" width="2" height="2">{BOX}<mask label="human figure" '
                         f'rle="{runs}" left="0" top="0" width="2" height="2" group_id="1"/></image>')
    assert_one_line_error(result, "annotations.xml", "rle", "mask runs cover")
    assert not (tmp_path / "out.json").exists()


def test_editor_save_body_with_wrapping_runs_is_refused(tmp_path, coco_with_images):
    """The editor's save body carries the same run lengths (``figures[].mask``) as the CVAT mask."""
    image = coco_with_images["images"][0]
    height, width = image["height"], image["width"]
    runs = [2 ** 62, 2 ** 62, 2 ** 62, 2 ** 62 + height * width]
    script = f"""
import json
from amateur_drawings.annotate import open_source
from amateur_drawings.errors import AmateurDrawingsError
source = open_source("ann.json", "images", "out.json")
item = source.item("{image['id']}")
figures = [dict(f, mask={runs!r}) for f in item["figures"]]
try:
    source.save("{image['id']}", 0, figures)
except AmateurDrawingsError as error:
    print("refused:", error)
"""
    result = run_isolated(["-c", script], tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "refused:" in result.stdout and "mask runs cover" in result.stdout, result.stdout
    assert not (tmp_path / "out.json").exists()


def test_cvat_image_past_2_to_the_32_pixels_is_refused(import_cvat):
    result = import_cvat('<image id="0" name="a.png" width="70000" height="70000">'
                         '<box label="human figure" xtl="0" ytl="0" xbr="60000" ybr="60000" group_id="1"/>'
                         '<polygon label="human figure" points="0,0;60000,0;60000,60000" group_id="1"/></image>')
    assert_one_line_error(result, "annotations.xml", "70000", "65,535")


def test_label_studio_size_past_2_to_the_32_pixels_is_refused(tmp_path):
    common = {"to_name": "image", "original_width": 100000, "original_height": 100000}
    tasks = [{"id": 1, "data": {"image": "/data/a.png"}, "annotations": [{"result": [
        {"id": "r", "type": "rectanglelabels", "from_name": "bbox", **common,
         "value": {"x": 0, "y": 0, "width": 90, "height": 90, "rectanglelabels": ["human figure"]}},
        {"id": "p", "parentID": "r", "type": "polygonlabels", "from_name": "polygon", **common,
         "value": {"points": [[0, 0], [90, 0], [90, 90]], "polygonlabels": ["human figure"]}}]}]}]
    path = tmp_path / "tasks.json"
    path.write_text(json.dumps(tasks))
    result = run_cli(["annotate", str(path), "--import", "labelstudio", "--out", str(tmp_path / "out.json")],
                     tmp_path)
    assert_one_line_error(result, "tasks.json", "task 0", "100000")


def test_coco_image_record_past_2_to_the_32_pixels_is_refused_by_the_editor(tmp_path, tiny_coco_dict):
    coco = tiny_coco_dict()
    image = coco["images"][0]
    image["width"] = image["height"] = 70000
    for annotation in coco["annotations"]:
        if annotation["image_id"] == image["id"]:
            annotation["segmentation"] = [[0, 0, 60000, 0, 60000, 60000]]
            annotation.pop("keypoints", None), annotation.pop("num_keypoints", None)
    (tmp_path / "images").mkdir()
    (tmp_path / "images" / image["file_name"]).write_bytes(b"")
    (tmp_path / "ann.json").write_text(json.dumps(coco))
    script = f"""
from amateur_drawings.annotate import open_source
from amateur_drawings.errors import AmateurDrawingsError
try:
    source = open_source("ann.json", "images", "out.json")
    source.item("{image['id']}")
except AmateurDrawingsError as error:
    print("refused:", error)
"""
    result = run_isolated(["-c", script], tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "refused:" in result.stdout and "images[0].width" in result.stdout, result.stdout


def test_coco_polygon_far_outside_its_image_neither_hangs_nor_crashes(tmp_path, tiny_coco_dict):
    """Not in the issue: pycocotools walks a polygon's edges pixel by pixel in 32-bit integers, so one vertex at
    1e9 px in a 10 x 10 image crashes it (at 1e8 it runs for minutes). The rasteriser clips such polygons first."""
    script = """
from amateur_drawings.coco.masks import polygons_to_mask
print(int(polygons_to_mask([[0, 0, 1e9, 0, 0, 1e9]], 10, 10).sum()), int(polygons_to_mask([[0, 0, 1e8, 0, 0, 1e8]],
      20, 30).sum()))
"""
    result = run_isolated(["-c", script], tmp_path, timeout_s=60)
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.split() == ["100", "600"]


def test_rle_whose_counts_do_not_cover_its_size_is_an_annotation_error(tmp_path, tiny_coco_dict):
    """Not in the issue: an RLE in an annotation file whose counts miss its size reached pycocotools' decoder,
    whose ValueError came out as a traceback of the editor."""
    coco = tiny_coco_dict()
    image = coco["images"][0]
    annotation = next(a for a in coco["annotations"] if a["image_id"] == image["id"])
    annotation["segmentation"] = {"size": [image["height"], image["width"]], "counts": [1, 2, 3]}
    (tmp_path / "ann.json").write_text(json.dumps(coco))
    result = run_cli(["annotate", "ann.json", "--export", "cvat", "--out", "out.xml"], tmp_path)
    assert_one_line_error(result, "RLE")
