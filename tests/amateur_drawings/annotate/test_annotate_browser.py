"""The editor in a real browser: a joint dragged, the box resized, mask pixels painted and erased, one step undone,
saved; the written COCO file / character folder holds exactly those changes, and the corrected character animates."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import yaml
from PIL import Image
from scipy import ndimage

from amateur_drawings.annotate import CharacterSource, CocoSource, EditorServer
from amateur_drawings.coco.masks import rle_to_mask

VIEWPORT = {"width": 1300, "height": 900}


def disk(height, width, cx, cy, radius):
    """The editor's brush footprint: pixels whose centres lie within ``radius`` of (cx, cy)."""
    ys, xs = np.mgrid[0:height, 0:width]
    return (xs + 0.5 - cx) ** 2 + (ys + 0.5 - cy) ** 2 <= radius ** 2


def open_editor(page, server):
    page.set_viewport_size(VIEWPORT)
    page.goto(server.url)
    page.wait_for_selector("body[data-ready='1']", timeout=30000)
    page.keyboard.press("=")  # 100%: one image pixel per screen pixel, so screen moves are exact image moves
    assert page.evaluate("annotate.view().scale") == 1


def screen(page, x, y):
    return page.evaluate(f"annotate.toScreen({x}, {y})")


def drag(page, start_xy, delta_xy):
    x, y = screen(page, *start_xy)
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + delta_xy[0] / 2, y + delta_xy[1] / 2, steps=3)
    page.mouse.move(x + delta_xy[0], y + delta_xy[1], steps=3)
    page.mouse.up()


def click(page, xy):
    x, y = screen(page, *xy)
    page.mouse.click(x, y)


def isolated_joint(keypoints, far_from=(), min_px=12.0):
    """A visible joint with no other visible joint (nor any point of ``far_from``) within ``min_px``."""
    visible = [k for k in range(len(keypoints)) if keypoints[k][2] > 0]
    for k in visible:
        others = [keypoints[j][:2] for j in visible if j != k] + list(far_from)
        if all(np.hypot(*(np.asarray(keypoints[k][:2]) - o)) > min_px for o in others):
            return k
    raise AssertionError("no isolated joint")


def blank_point(mask, radius, inside):
    """A point whose brush disk is entirely figure (``inside``) or entirely background."""
    height, width = mask.shape
    for cy in range(int(radius) + 2, height - int(radius) - 2, 3):
        for cx in range(int(radius) + 2, width - int(radius) - 2, 3):
            footprint = disk(height, width, cx, cy, radius)
            if (mask[footprint].all() if inside else not mask[footprint].any()):
                return cx, cy
    raise AssertionError("no such point")


def edit_session(page, box, keypoints, mask, move_joint_by, resize_by, brush_radius=6.0):
    """Drag a joint, resize the box from its bottom-right handle, paint, erase, paint once more and undo that.
    Returns the expected box, keypoints and mask."""
    height, width = mask.shape
    x, y, w, h = box
    corner = (x + w, y + h)
    joint = isolated_joint(keypoints, far_from=[np.asarray(corner)])
    drag(page, keypoints[joint][:2], move_joint_by)
    expected_keypoints = np.array(keypoints, dtype=np.float64)
    expected_keypoints[joint, :2] += move_joint_by
    drag(page, corner, resize_by)
    expected_box = [x, y, w + resize_by[0], h + resize_by[1]]

    page.keyboard.press("2")  # brush
    expected_mask = mask.copy()
    paint_at = blank_point(mask, brush_radius, inside=False)
    click(page, paint_at)
    expected_mask |= disk(height, width, *paint_at, brush_radius)
    page.keyboard.press("3")  # eraser
    erase_at = blank_point(mask, brush_radius, inside=True)
    click(page, erase_at)
    expected_mask &= ~disk(height, width, *erase_at, brush_radius)
    page.keyboard.press("2")
    undone_at = blank_point(expected_mask | disk(height, width, *paint_at, brush_radius + 4), brush_radius, inside=False)
    click(page, undone_at)
    assert page.evaluate("document.body.dataset.undo") == "5"
    page.keyboard.press("z")
    assert page.evaluate("document.body.dataset.undo") == "4"
    return expected_box, expected_keypoints, expected_mask, joint


def test_coco_edits_are_saved_exactly(synth_dir, tmp_path, browser_page):
    source_path, out_path = synth_dir / "annotations.json", tmp_path / "fixed.json"
    source_bytes = source_path.read_bytes()
    coco = json.loads(source_bytes)
    first = coco["annotations"][0]
    image = coco["images"][0]
    height, width = image["height"], image["width"]
    editor = CocoSource(source_path, synth_dir / "images", out_path)
    mask = rle_to_mask(_rle_of(first, height, width))
    keypoints = np.reshape(first["keypoints"], (-1, 3))
    page = browser_page
    with EditorServer(editor) as server:
        open_editor(page, server)
        expected_box, expected_keypoints, expected_mask, joint = edit_session(
            page, first["bbox"], keypoints, mask, move_joint_by=(7, -5), resize_by=(-6, -4))
        page.keyboard.press("s")
        page.wait_for_selector("body[data-saved='1']", timeout=30000)
        assert page.inner_text("#error") == ""
        assert page.errors == []
        shot = tmp_path / "editor.png"
        page.screenshot(path=str(shot))
    assert source_path.read_bytes() == source_bytes  # the source is never touched
    written = json.loads(out_path.read_text())
    saved = written["annotations"][0]
    assert saved["bbox"] == pytest.approx(expected_box, abs=1e-9)
    np.testing.assert_allclose(np.reshape(saved["keypoints"], (-1, 3)), expected_keypoints, atol=1e-9)
    assert np.array_equal(rle_to_mask(saved["segmentation"]), expected_mask)
    assert saved["area"] == int(expected_mask.sum())
    assert saved["edits"] == {"bbox": True, "mask": True, "keypoints": True}
    changed = np.flatnonzero(np.any(np.reshape(saved["keypoints"], (-1, 3)) != keypoints, axis=1))
    assert changed.tolist() == [joint]
    # Everything else is as it came: other annotations, images, categories.
    assert written["annotations"][1:] == coco["annotations"][1:]
    assert written["images"] == coco["images"] and written["categories"] == coco["categories"]
    assert {k: v for k, v in saved.items() if k not in ("bbox", "keypoints", "segmentation", "area", "edits")} == \
        {k: v for k, v in first.items() if k not in ("bbox", "keypoints", "segmentation", "area")}


def _rle_of(annotation, height, width):
    from amateur_drawings.coco.masks import mask_to_rle, polygons_to_mask

    segmentation = annotation["segmentation"]
    return segmentation if isinstance(segmentation, dict) else mask_to_rle(polygons_to_mask(segmentation, height,
                                                                                            width))


def test_stale_page_gets_a_clear_error_and_keeps_its_edits(synth_dir, tmp_path, browser_page, playwright_second_page):
    out_path = tmp_path / "fixed.json"
    editor = CocoSource(synth_dir / "annotations.json", synth_dir / "images", out_path)
    first_page, second_page = browser_page, playwright_second_page
    with EditorServer(editor) as server:
        open_editor(first_page, server)
        open_editor(second_page, server)
        first_page.keyboard.press("ArrowDown")  # each page nudges the box by one pixel
        second_page.keyboard.press("ArrowRight")
        first_page.keyboard.press("s")
        first_page.wait_for_selector("body[data-saved='1']", timeout=30000)
        saved = out_path.read_bytes()
        second_page.keyboard.press("s")
        second_page.wait_for_selector("#error:not(:empty)", timeout=30000)
        message = second_page.inner_text("#error")
        assert "newer work" in message and "revision 1" in message and "still on this page" in message
        assert out_path.read_bytes() == saved  # nothing lost: the first page's save stands
        assert second_page.evaluate("document.body.dataset.undo") == "1"  # and the second page keeps its edit
        second_page.keyboard.press("Shift+R")  # reload: the first page's work appears, and saving works again
        second_page.wait_for_selector("#status:has-text('reloaded')", timeout=30000)
        second_page.keyboard.press("ArrowRight")
        second_page.keyboard.press("s")
        second_page.wait_for_selector("body[data-saved='2']", timeout=30000)
    box = json.loads(out_path.read_text())["annotations"][0]["bbox"]
    original = json.loads((synth_dir / "annotations.json").read_text())["annotations"][0]["bbox"]
    assert box[:2] == [original[0] + 1, original[1] + 1]  # both pages' nudges, neither lost
    assert json.loads(out_path.read_text())["annotations"][0]["edits"]["bbox"] is True


def test_character_edits_are_saved_and_reanimate(sample_data_dir, tmp_path, browser_page):
    from amateur_drawings.animate import animate_character_folder, load_character

    folder = tmp_path / "char1"
    shutil.copytree(sample_data_dir / "characters" / "char1", folder)
    originals = {name: (folder / name).read_bytes() for name in ("texture.png", "mask.png", "char_cfg.yaml")}
    texture = np.asarray(Image.open(folder / "texture.png").convert("RGBA"))
    mask = np.asarray(Image.open(folder / "mask.png").convert("L")) > 0
    config = yaml.safe_load(originals["char_cfg.yaml"])
    names = [joint["name"] for joint in config["skeleton"]]
    keypoints = np.array([joint["loc"] + [2] for joint in config["skeleton"]], dtype=np.float64)
    height, width = mask.shape
    page = browser_page
    with EditorServer(CharacterSource(folder)) as server:
        open_editor(page, server)
        # The bottom-right handle pulled in by (-12, -9): the texture is cropped to 0..W-12, 0..H-9.
        expected_box, expected_keypoints, expected_mask, joint = edit_session(
            page, [0, 0, width, height], keypoints, mask, move_joint_by=(9, 6), resize_by=(-12, -9))
        page.keyboard.press("s")
        page.wait_for_selector("body[data-saved='1']", timeout=30000)
        assert page.inner_text("#error") == ""
        assert page.errors == []
    x1, y1 = width - 12, height - 9
    assert expected_box == [0, 0, x1, y1]
    saved_texture = np.asarray(Image.open(folder / "texture.png").convert("RGBA"))
    saved_mask = np.asarray(Image.open(folder / "mask.png").convert("L")) > 0
    assert np.array_equal(saved_texture, texture[:y1, :x1])
    assert np.array_equal(saved_mask, expected_mask[:y1, :x1])
    saved_config = yaml.safe_load((folder / "char_cfg.yaml").read_text())
    assert (saved_config["width"], saved_config["height"]) == (x1, y1)
    assert [j["name"] for j in saved_config["skeleton"]] == names
    locations = np.array([j["loc"] for j in saved_config["skeleton"]], dtype=np.float64)
    np.testing.assert_array_equal(locations, np.round(expected_keypoints[:, :2]))
    assert np.flatnonzero(np.any(locations != keypoints[:, :2], axis=1)).tolist() == [joint]
    edits = json.loads((folder / "annotate_edits.json").read_text())["edits"]
    assert edits == {"bbox": True, "mask": True, "keypoints": True}
    for name, content in originals.items():  # the originals are kept
        assert (folder / "annotate_backup" / name).read_bytes() == content

    # `animate --character` uses the corrections.
    character = load_character(folder)
    assert (character.width, character.height) == (x1, y1)
    np.testing.assert_array_equal(character.skeleton.position(names[joint]), locations[joint])
    result = animate_character_folder(folder, "dab", [tmp_path / "dab.gif"], max_frames=3, max_size_px=96)
    assert result.frames == 3 and (tmp_path / "dab.gif").stat().st_size > 0
    frame = np.asarray(Image.open(tmp_path / "dab.gif").convert("RGBA"))
    assert frame[..., 3].any()


@pytest.fixture
def playwright_second_page(browser_page):
    """A second tab of the same browser (another page open on the same editor)."""
    page = browser_page.context.new_page()
    page.errors = []
    page.on("pageerror", lambda error: page.errors.append(str(error)))
    yield page
    page.close()


def save_and_read(page, out_path, revision):
    page.keyboard.press("s")
    page.wait_for_selector(f"body[data-saved='{revision}']", timeout=30000)
    assert page.inner_text("#error") == ""
    saved = json.loads(out_path.read_text())["annotations"][0]
    return saved, rle_to_mask(saved["segmentation"]) if isinstance(saved["segmentation"], dict) else None


def test_mask_and_joint_tools(synth_dir, tmp_path, browser_page):
    """Keep largest, fill holes, lasso add and remove, segmentation in the box, visibility, left/right swap,
    next/previous: each checked in the saved file."""
    from amateur_drawings.coco.schema import KEYPOINT_FLIP_PAIRS
    from amateur_drawings.images.load import load_image
    from amateur_drawings.segment.image_processing import segment

    source_path, out_path = synth_dir / "annotations.json", tmp_path / "fixed.json"
    coco = json.loads(source_path.read_text())
    first, image = coco["annotations"][0], coco["images"][0]
    height, width = image["height"], image["width"]
    mask = rle_to_mask(_rle_of(first, height, width))
    keypoints = np.reshape(first["keypoints"], (-1, 3)).astype(float)
    page = browser_page
    with EditorServer(CocoSource(source_path, synth_dir / "images", out_path)) as server:
        open_editor(page, server)
        page.keyboard.press("2")
        click(page, blank_point(mask, 6, inside=False))  # a stray blob away from the figure ...
        page.keyboard.press("g")  # ... is dropped by "keep largest"
        saved, saved_mask = save_and_read(page, out_path, 1)
        assert saved["segmentation"] == first["segmentation"] and saved["edits"]["mask"] is False

        page.keyboard.press("3")
        hole = blank_point(mask, 5, inside=True)  # figure all round, so erasing makes a hole
        while int(page.inner_text("#brush-value")) > 6:  # brush 12 -> 10 -> 8 -> 6 px
            page.keyboard.press("[")
        assert page.inner_text("#brush-value") == "6"
        click(page, hole)
        saved, saved_mask = save_and_read(page, out_path, 2)
        assert np.array_equal(saved_mask, mask & ~disk(height, width, *hole, 3))
        page.keyboard.press("f")  # fill holes (4-connected background from the border stays background)
        saved, saved_mask = save_and_read(page, out_path, 3)
        assert np.array_equal(saved_mask, ndimage.binary_fill_holes(mask))
        mask = saved_mask

        x0, y0 = blank_point(np.pad(mask, 10)[10:-10, 10:-10] | mask, 12, inside=False)
        corners = [(x0 - 8, y0 - 8), (x0 + 8, y0 - 8), (x0 + 8, y0 + 8), (x0 - 8, y0 + 8)]
        for tool in ("4", "5"):
            page.keyboard.press(tool)
            points = [screen(page, *c) for c in corners]
            page.mouse.move(*points[0])
            page.mouse.down()
            for point in points[1:] + points[:1]:
                page.mouse.move(*point, steps=4)
            page.mouse.up()
            saved, saved_mask = save_and_read(page, out_path, 4 if tool == "4" else 5)
            square = np.zeros_like(mask)
            square[y0 - 7:y0 + 7, x0 - 7:x0 + 7] = True
            outside = np.ones_like(mask)
            outside[y0 - 9:y0 + 9, x0 - 9:x0 + 9] = False
            if tool == "4":
                assert saved_mask[square].all() and np.array_equal(saved_mask[outside], mask[outside])
            else:
                assert np.array_equal(saved_mask, mask)

        page.keyboard.press("r")  # the image-processing segmentation inside the box
        page.wait_for_selector("#status:has-text('segmented')", timeout=30000)
        saved, saved_mask = save_and_read(page, out_path, 6)
        pixels = load_image(synth_dir / "images" / image["file_name"], mode="RGB")
        expected_mask = segment(pixels, bbox_xywh=first["bbox"]).mask > 0
        assert np.array_equal(saved_mask, expected_mask), (saved_mask.sum(), expected_mask.sum(),
                                                           (saved_mask != expected_mask).sum())

        page.keyboard.press("1")
        joint = isolated_joint(keypoints)
        click(page, keypoints[joint][:2])  # select it
        assert page.inner_text("#joint-label").startswith(coco["categories"][0]["keypoints"][joint])
        page.keyboard.press("h")  # hidden
        page.keyboard.press("X")  # swap every left/right pair
        saved, _ = save_and_read(page, out_path, 7)
        expected = keypoints.copy()
        expected[joint, 2] = 1 if keypoints[joint, 2] == 2 else 2
        for left, right in KEYPOINT_FLIP_PAIRS:
            expected[[left, right]] = expected[[right, left]]
        np.testing.assert_array_equal(np.reshape(saved["keypoints"], (-1, 3)), expected)

        page.keyboard.press("+")  # zoom, then fit
        assert page.evaluate("annotate.view().scale") == pytest.approx(1.25)
        page.keyboard.press("0")
        assert page.evaluate("annotate.view().scale") > 2  # a 256-px image in an 1000x900 stage
        page.keyboard.press("n")
        page.wait_for_selector("#progress:has-text('2 / 3')", timeout=30000)
        page.wait_for_selector("body[data-ready='1']", timeout=30000)
        assert page.inner_text("#item-label").startswith(coco["images"][1]["file_name"])
        two = [image_id for image_id in (i["id"] for i in coco["images"])
               if sum(a["image_id"] == image_id for a in coco["annotations"]) == 2]
        assert two == [coco["images"][2]["id"]]
        page.keyboard.press("n")
        page.wait_for_selector("#progress:has-text('3 / 3')", timeout=30000)
        page.wait_for_selector("body[data-ready='1']", timeout=30000)
        assert page.inner_text("#figure-label").startswith("figure 1 / 2")
        page.keyboard.press("Tab")  # the image's second figure
        assert page.inner_text("#figure-label").startswith("figure 2 / 2")
        page.keyboard.press("p")
        page.wait_for_selector("#progress:has-text('2 / 3')", timeout=30000)
        assert page.errors == []


def test_joints_on_one_spot_separate_with_one_drag_and_the_joint_overlay_follows(sample_data_dir, tmp_path,
                                                                                 browser_page):
    """char1's root and hip lie on one pixel: a click selects the nearest, the next click the other, and one drag
    moves the selected one off. A folder's joint_overlay.png (the reference tool writes one) is redrawn on save."""
    from amateur_drawings.animate.character import JOINT_OVERLAY_FILE, joint_overlay, load_character, save_joint_overlay

    folder = tmp_path / "char1"
    shutil.copytree(sample_data_dir / "characters" / "char1", folder)
    save_joint_overlay(load_character(folder), folder)
    old_overlay = (folder / JOINT_OVERLAY_FILE).read_bytes()
    config = yaml.safe_load((folder / "char_cfg.yaml").read_text())
    names = [joint["name"] for joint in config["skeleton"]]
    locations = {joint["name"]: joint["loc"] for joint in config["skeleton"]}
    spot = locations["root"]
    assert locations["hip"] == spot  # the reason for the feature
    page = browser_page
    with EditorServer(CharacterSource(folder)) as server:
        open_editor(page, server)
        click(page, spot)
        assert page.inner_text("#joint-label").startswith("root")
        assert "2 joints here (root, hip)" in page.inner_text("#status")
        click(page, spot)
        assert page.inner_text("#joint-label").startswith("hip")
        click(page, spot)
        assert page.inner_text("#joint-label").startswith("root")
        click(page, spot)
        drag(page, spot, (15, 10))  # the selected one, hip, and only it
        assert page.inner_text("#joint-label").startswith("hip")
        page.keyboard.press("s")
        page.wait_for_selector("body[data-saved='1']", timeout=30000)
        assert page.inner_text("#error") == "" and page.errors == []
    saved = {joint["name"]: joint["loc"] for joint in yaml.safe_load((folder / "char_cfg.yaml").read_text())["skeleton"]}
    assert saved["hip"] == [spot[0] + 15, spot[1] + 10] and saved["root"] == spot
    assert {name: saved[name] for name in names if name != "hip"} == {n: locations[n] for n in names if n != "hip"}
    overlay = np.asarray(Image.open(folder / JOINT_OVERLAY_FILE).convert("RGB"))
    assert np.array_equal(overlay, joint_overlay(load_character(folder)))  # the saved rig, not the old one
    assert (folder / JOINT_OVERLAY_FILE).read_bytes() != old_overlay
    assert (folder / "annotate_backup" / JOINT_OVERLAY_FILE).read_bytes() == old_overlay
