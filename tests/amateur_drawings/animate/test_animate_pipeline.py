"""Photo -> character through stand-in ONNX graphs that honour the exporter's contract; the CLI; no torch."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
from onnx_stand_ins import constant_model, detector_model
from PIL import Image

from amateur_drawings.animate.character import load_character
from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.pipeline import character_from_photo, load_detector, load_pose
from amateur_drawings.cli.main import main
from amateur_drawings.coco.schema import KEYPOINT_NAMES
from amateur_drawings.datasets.heatmaps import apply_affine, box_to_center_scale, crop_affine, keypoints_to_heatmaps
from amateur_drawings.errors import ImageLoadError, SegmentationError
from amateur_drawings.inference import ModelError
from amateur_drawings.inference.metadata import pose_metadata

OFFSET = np.array([60, 50])
PHOTO_HW = (720, 640)


def pose_model(path, keypoints_xy: np.ndarray, bbox_xywh) -> str:
    """Heatmaps peaking where ``keypoints_xy`` (photo pixels) fall in the crop of ``bbox_xywh``."""
    center, scale = box_to_center_scale(np.asarray(bbox_xywh, float), 0.75, 1.25)
    affine = crop_affine(center, scale, (192, 256))
    crop_points = apply_affine(keypoints_xy, affine)
    heatmaps, _ = keypoints_to_heatmaps(np.concatenate([crop_points, np.full((17, 1), 2.0)], 1), (192, 256), 4, 2.0)
    # A constant graph cannot see the mirrored crop, so the stand-in turns the flip test off in its metadata.
    metadata = {**pose_metadata("stand-in", (192, 256), 4), "flip_test": "false"}
    return constant_model(path, {"heatmaps": heatmaps[None].astype(np.float32)}, ["batch", 3, 256, 192], metadata)


@pytest.fixture(scope="module")
def photo(sample_data_dir):
    """char1's drawing on a larger sheet of white paper, its mask and its COCO keypoints in photo pixels."""
    character = load_character(sample_data_dir / "characters" / "char1")
    image = np.full((*PHOTO_HW, 3), 255, np.uint8)
    h, w = character.mask.shape
    image[OFFSET[1]:OFFSET[1] + h, OFFSET[0]:OFFSET[0] + w] = character.texture[..., :3]
    mask = np.zeros(PHOTO_HW, bool)
    mask[OFFSET[1]:OFFSET[1] + h, OFFSET[0]:OFFSET[0] + w] = character.mask
    s = character.skeleton
    joint_of = {"nose": "neck", "left_eye": "neck", "right_eye": "neck", "left_ear": "neck", "right_ear": "neck",
                "left_wrist": "left_hand", "right_wrist": "right_hand", "left_ankle": "left_foot", "right_ankle": "right_foot"}
    keypoints = np.array([s.position(joint_of.get(name, name)) for name in KEYPOINT_NAMES]) + OFFSET
    return image, mask, keypoints, character


def figure_box(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float)


def _box_iou_xywh(a, b) -> float:
    ax0, ay0, aw, ah = a
    bx0, by0, bw, bh = b
    inter = max(0, min(ax0 + aw, bx0 + bw) - max(ax0, bx0)) * max(0, min(ay0 + ah, by0 + bh) - max(ay0, by0))
    return inter / (aw * ah + bw * bh - inter)


def test_a_figure_found_in_two_halves_gets_its_mask_box_and_the_rig_follows_the_keypoints(photo, tmp_path):
    image, mask, keypoints, character = photo
    x0, y0, x1, y1 = figure_box(mask)
    middle = (y0 + y1) / 2
    boxes = [[x0, y0, x1, middle + 10], [x0 + 20, middle - 10, x1 - 20, y1], [0, 0, 30, 30]]
    masks = np.stack([mask, mask, np.zeros_like(mask)])
    detector = load_detector(detector_model(tmp_path / "det.onnx", boxes, [0.9, 0.8, 0.1], masks))
    figure_xywh = [x0, y0, x1 - x0, y1 - y0]
    pose = load_pose(pose_model(tmp_path / "pose.onnx", keypoints, figure_xywh))
    result = character_from_photo(image, detector, pose)
    assert result.num_detections == 2  # the 0.1-score box is under the model's threshold
    # The top half is the chosen detection; the figure's mask (one region across both halves) gives the box.
    np.testing.assert_allclose(result.detected_box_xywh, [x0, y0, x1 - x0, middle + 10 - y0])
    assert result.box_source == "mask" and _box_iou_xywh(result.bbox_xywh, figure_xywh) > 0.9
    assert [c["chosen"] for c in result.candidates] == [True, False]
    # The pose model is given the refined box: a stand-in that reads the joints right only on that crop.
    pose = load_pose(pose_model(tmp_path / "pose_refined.onnx", keypoints, result.bbox_xywh))
    result = character_from_photo(image, detector, pose)
    assert np.abs(result.keypoints[:, :2] - keypoints).max() < 8.0
    crop_origin = np.floor(result.bbox_xywh[:2])
    rig = result.character.skeleton.positions + crop_origin
    assert np.abs(rig - (character.skeleton.positions + OFFSET)).max() < 8.0
    # The image-processing segmentation (default) finds the drawn figure.
    crop_mask = np.zeros(PHOTO_HW, bool)
    cx, cy = crop_origin.astype(int)
    crop_mask[cy:cy + result.character.height, cx:cx + result.character.width] = result.character.mask
    iou = (crop_mask & mask).sum() / (crop_mask | mask).sum()
    assert iou > 0.8
    # With "maskrcnn" the detector's mask is used as it is.
    masked = character_from_photo(image, detector, pose, segmentation="maskrcnn")
    crop_mask[:] = False
    cx, cy = np.floor(masked.bbox_xywh[:2]).astype(int)
    crop_mask[cy:cy + masked.character.height, cx:cx + masked.character.width] = masked.character.mask
    assert (crop_mask & mask).sum() / (crop_mask | mask).sum() > 0.99


def test_no_detection_is_no_figure_the_page_is_never_taken_for_one(photo, tmp_path):
    """Nothing detected: the photo path stops; it used to segment the whole photo and rig the sheet, the table or a
    drawn house. Checked on the generator's hard negatives (blank pages, pages of scenery only) of a seed no model
    build trains on (seed 1)."""
    from amateur_drawings.synth import SynthConfig, generate_sample

    image, _, keypoints, _ = photo
    detector = load_detector(detector_model(tmp_path / "none.onnx", np.zeros((0, 4)), np.zeros(0), np.zeros((0, *PHOTO_HW))))
    pose = load_pose(pose_model(tmp_path / "pose.onnx", keypoints, [0, 0, PHOTO_HW[1], PHOTO_HW[0]]))
    for segmentation in ("image", "maskrcnn", "auto"):
        with pytest.raises(SegmentationError, match=r"^photo\.png: the detector found no figure \(no detection "
                                                    r"scored 0\.5 or more\)$"):
            character_from_photo(image, detector, pose, segmentation=segmentation, source="photo.png")
    config = SynthConfig.model_validate({"page": {"blank_page_prob": 0.5, "scenery_page_prob": 0.5},
                                         "photo": {"image_long_side_px": 256}})
    kinds = set()
    for index in range(4):
        sample = generate_sample(index, 1, config)
        kinds.add(sample.attributes["page_kind"])
        assert sample.figures == ()
        with pytest.raises(SegmentationError, match="found no figure"):
            character_from_photo(sample.image, detector, pose, source=f"negative{index}.png")
    assert kinds == {"blank", "scenery"}
    blank = np.full_like(image, 255)
    with pytest.raises(ImageLoadError, match=r"^blank\.png: photo is blank"):
        character_from_photo(blank, detector, pose, source="blank.png")


def test_degenerate_boxes_and_blank_crops_give_way_to_the_figure_and_none_left_is_no_figure(photo, tmp_path, capsys):
    """An untrained detector's boxes (the paper-size test's random detector chose a 1 x 1 px one and the photo path
    stopped with "crop ... leaves no image"): boxes under MIN_FIGURE_SIDE_PX a side are skipped, a candidate whose
    crop segments no figure (blank paper) gives way to the next; with none left, the one-line "no figure" error."""
    image, mask, keypoints, _ = photo
    # More paper on the right, to a 1,000 px long side (the stand-in's outputs are in the detection copy's frame).
    image = np.concatenate([image, np.full((PHOTO_HW[0], 360, 3), 255, np.uint8)], axis=1)
    mask = np.concatenate([mask, np.zeros((PHOTO_HW[0], 360), bool)], axis=1)
    Image.fromarray(image).save(tmp_path / "photo.png")
    x0, y0, x1, y1 = figure = figure_box(mask)
    speck, sliver = [300, 300, 301, 301], [10, 10, 10.4, 600]
    blank_right, blank_top = [590, 60, 990, 660], [600, 20, 980, 400]  # white paper beside the drawing
    in_box = np.zeros((4, *mask.shape), bool)
    for index, (bx0, by0, bx1, by1) in enumerate(np.array([speck, sliver, blank_right, blank_top]).astype(int)):
        in_box[index, by0:by1 + 1, bx0:bx1 + 1] = True
    pose = load_pose(pose_model(tmp_path / "pose.onnx", keypoints, [x0, y0, x1 - x0, y1 - y0]))

    def detector(name, boxes, masks):
        scores = [0.99, 0.98, 0.97, 0.6][:len(boxes)]  # the figure, last, scores lowest
        return load_detector(detector_model(tmp_path / name, boxes, scores, np.stack(masks)))

    everything = detector("all.onnx", [speck, sliver, blank_right, figure], [in_box[0], in_box[1], in_box[2], mask])
    result = character_from_photo(image, everything, pose, source="photo.png")
    np.testing.assert_allclose(result.detected_box_xywh, [x0, y0, x1 - x0, y1 - y0])
    assert result.box_source == "mask" and result.num_detections == 4
    assert [(c["box_xywh"], c["chosen"]) for c in result.candidates] == [
        ([590, 60, 400, 600], False), ([x0, y0, x1 - x0, y1 - y0], True)]  # the blank crop ranks first, gives way
    # A rank the user picks is never replaced: the blank crop's own one-line error.
    with pytest.raises(SegmentationError, match=r"^photo\.png: segment: no figure found in the 400x600 px crop "
                                                r"[^\n]*$"):
        character_from_photo(image, everything, pose, source="photo.png", figure=0)
    blanks = detector("blanks.onnx", [speck, blank_right, blank_top], [in_box[0], in_box[2], in_box[3]])
    with pytest.raises(SegmentationError, match=r"^photo\.png: the detector found no figure: none of its 2 "
                                                r"candidate\(s\) segments one \(the first: segment: no figure found "):
        character_from_photo(image, blanks, pose, source="photo.png")
    degenerate = detector("degenerate.onnx", [speck, sliver], [in_box[0], in_box[1]])
    for segmentation in ("image", "maskrcnn", "auto"):
        with pytest.raises(SegmentationError, match=r"^photo\.png: the detector found no figure \(its 2 detection\(s\) "
                                                    r"have boxes under 4 px a side in the photo\)$"):
            character_from_photo(image, degenerate, pose, segmentation=segmentation, source="photo.png")
    capsys.readouterr()
    assert main(["animate", str(tmp_path / "photo.png"), "--detector", str(tmp_path / "degenerate.onnx"), "--pose",
                 str(tmp_path / "pose.onnx"), "--out", str(tmp_path / "out.gif")]) == 1
    error = capsys.readouterr().err.strip()
    assert error.endswith("the detector found no figure (its 2 detection(s) have boxes under 4 px a side in the "
                          "photo)") and "\n" not in error and "Traceback" not in error


def test_wrong_model_role_is_refused(photo, tmp_path):
    _, _, keypoints, _ = photo
    path = pose_model(tmp_path / "pose.onnx", keypoints, [0, 0, 100, 100])
    with pytest.raises(ModelError, match="expected 'detector'"):
        load_detector(path)


def test_cli_photo_and_character_paths(photo, tmp_path, sample_data_dir, capsys):
    image, mask, keypoints, _ = photo
    Image.fromarray(image).save(tmp_path / "photo.png")
    det = detector_model(tmp_path / "det.onnx", [figure_box(mask)], [0.9], mask[None])
    x0, y0, x1, y1 = figure_box(mask)
    pose = pose_model(tmp_path / "pose.onnx", keypoints, [x0, y0, x1 - x0, y1 - y0])
    code = main(["animate", str(tmp_path / "photo.png"), "--detector", det, "--pose", pose, "--motion", "zombie",
                 "--out", str(tmp_path / "out.gif"), "--max-frames", "3", "--max-size", "160",
                 "--save-character", str(tmp_path / "char"), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["frames"] == 3 and summary["detections"] == 1
    assert (tmp_path / "out.gif").is_file()
    code = main(["animate", "--character", str(tmp_path / "char"), "--motion", "jumping_jacks", "--out",
                 str(tmp_path / "again.mp4"), "--max-frames", "2", "--max-size", "120", "--projection", "compare"])
    assert code == 0 and (tmp_path / "again.mp4").stat().st_size > 0
    printed = capsys.readouterr().out  # a short human summary by default
    assert printed.startswith(f"wrote {tmp_path / 'again.mp4'}") and "2 frames" in printed and "{" not in printed
    assert main(["animate", "--character", "char2", "--motion", "zombie", "--out", str(tmp_path / "named.gif"),
                 "--max-frames", "2", "--max-size", "96"]) == 0  # a shipped sample character by name
    assert (tmp_path / "named.gif").stat().st_size > 0
    capsys.readouterr()
    assert main(["animate", "--character", str(sample_data_dir / "characters" / "char1"), "--motion", "moonwalk",
                 "--out", str(tmp_path / "x.gif")]) == 1
    assert "neither a BVH file nor a built-in motion" in capsys.readouterr().err


def test_importing_the_animation_path_does_not_import_torch():
    code = ("import sys, amateur_drawings.animate, amateur_drawings.animate.api, amateur_drawings.animate.pipeline, "
            "amateur_drawings.cli.animate; "
            "assert 'torch' not in sys.modules, 'torch was imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_the_animation_job_imports_neither_torch_nor_scipy(tmp_path):
    """The whole `animate --character` job (its ARAP solved by the C extension's envelope Cholesky): SciPy's sparse
    modules were half of its import time; torch never belongs on the animation path."""
    code = ("import sys; from amateur_drawings.cli.main import main; "
            f"assert main(['animate', '--character', 'char1', '--motion', 'dab', '--max-frames', '3', '--max-size', "
            f"'96', '--out', {str(tmp_path / 'x.gif')!r}]) == 0; "
            "from amateur_drawings.animate.native import solve; "
            "heavy = [m for m in ('torch', 'scipy', 'sklearn') if m in sys.modules]; "
            "assert heavy == ([] if solve is not None else ['scipy']), heavy")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_per_image_selector_falls_back_to_the_detector_mask(photo):
    from amateur_drawings.animate.pipeline import IMAGE_PROCESSING_PARAMS, select_mask
    from amateur_drawings.errors import SegmentationError
    from amateur_drawings.segment.image_processing import segment

    image, mask, _, _ = photo
    box_xyxy = figure_box(mask)
    x0, y0, x1, y1 = box_xyxy
    box = np.array([x0, y0, x1 - x0, y1 - y0])
    image_mask = segment(image, IMAGE_PROCESSING_PARAMS, bbox_xywh=box).mask > 0

    # A detector's mask is a soft blob, a little larger than the ink: the tight image-processing mask is kept.
    blob = cv2.dilate(mask.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    chosen, which = select_mask(image_mask, blob, box)
    assert which == "image" and (chosen & mask).sum() / (chosen | mask).sum() > 0.8
    # The detector sees a figure twice as large as the image-processing mask: the outline must have been open.
    rectangle = np.zeros_like(mask)
    rectangle[int(y0):int(y1), int(x0):int(x1)] = True
    assert select_mask(image_mask, rectangle, box)[1] == "maskrcnn"
    # Blank paper: the image-processing method finds nothing, the detector's mask is used.
    blank = np.full_like(image, 255)
    with pytest.raises(SegmentationError):
        segment(blank, IMAGE_PROCESSING_PARAMS, bbox_xywh=box)
    chosen, which = select_mask(None, mask, box)
    assert which == "maskrcnn" and (chosen == mask).all()


def test_animate_photo_and_character_folder_in_one_call(photo, tmp_path, sample_data_dir):
    from amateur_drawings.animate import animate_character_folder, animate_photo

    image, mask, keypoints, _ = photo
    x0, y0, x1, y1 = figure_box(mask)
    det = detector_model(tmp_path / "det.onnx", [[x0, y0, x1, y1]], [0.9], mask[None])
    pose = pose_model(tmp_path / "pose.onnx", keypoints, [x0, y0, x1 - x0, y1 - y0])
    Image.fromarray(image).save(tmp_path / "photo.png")
    result = animate_photo(tmp_path / "photo.png", det, pose, "jumping", [tmp_path / "a.gif", tmp_path / "a.mp4"],
                           max_frames=3, max_size_px=160, save_character_dir=tmp_path / "char")
    assert [p.name for p in result.outputs] == ["a.gif", "a.mp4"] and all(p.stat().st_size > 0 for p in result.outputs)
    assert result.frames == 3 and result.detections == 1 and (tmp_path / "char" / "char_cfg.yaml").is_file()
    assert {"load models", "detect", "segment", "pose", "retarget, ARAP, palette frames", "render+encode"} <= set(result.timings_s)
    assert result.total_s == pytest.approx(sum(result.timings_s.values()))
    json.dumps(result.summary())  # JSON-ready
    again = animate_character_folder(sample_data_dir / "characters" / "char3", "zombie", [tmp_path / "b.gif"],
                                     max_frames=2, max_size_px=120)
    assert again.outputs == [tmp_path / "b.gif"] and again.planes["legs"] == "sagittal"
    with pytest.raises(AnimationError, match="must end in .gif, .mp4 or .glb"):
        animate_character_folder(sample_data_dir / "characters" / "char3", "zombie", [tmp_path / "b.avi"])


def test_the_other_detections_are_candidates_to_switch_to_and_open_in_the_editor(photo, tmp_path, capsys):
    from amateur_drawings.annotate.sources import open_source
    from amateur_drawings.coco import load_coco

    image, mask, keypoints, _ = photo
    Image.fromarray(image).save(tmp_path / "photo.png")
    x0, y0, x1, y1 = figure_box(mask)
    ball = [x1 - 40, y1 - 60, x1 + 40, y1 + 20]  # a drawn ball beside the figure, found with a lower score
    masks = np.stack([mask, np.zeros_like(mask)])
    det = detector_model(tmp_path / "det.onnx", [figure_box(mask), ball], [0.9, 0.6], masks)
    pose = pose_model(tmp_path / "pose.onnx", keypoints, [x0, y0, x1 - x0, y1 - y0])
    common = ["animate", str(tmp_path / "photo.png"), "--detector", det, "--pose", pose, "--max-frames", "2",
              "--max-size", "96", "--json"]
    assert main([*common, "--out", str(tmp_path / "a.gif"), "--save-character", str(tmp_path / "char")]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert [c["chosen"] for c in summary["candidates"]] == [True, False]
    np.testing.assert_allclose(summary["detected_box_xywh"], [x0, y0, x1 - x0, y1 - y0])
    dataset = load_coco(tmp_path / "char" / "candidates.json")
    assert len(dataset.annotations_for(1)) == 2
    item = open_source(tmp_path / "char" / "candidates.json", images_dir=tmp_path,
                       out_path=tmp_path / "corrected.json").item("1")
    assert len(item["figures"]) == 2
    # --figure 1: the ball's candidate is animated instead (its box, the mask found there).
    assert main([*common, "--out", str(tmp_path / "b.gif"), "--figure", "1"]) == 0
    switched = json.loads(capsys.readouterr().out)
    assert [c["chosen"] for c in switched["candidates"]] == [False, True]
    assert switched["detected_box_xywh"][0] == pytest.approx(ball[0])
    assert main([*common, "--out", str(tmp_path / "c.gif"), "--figure", "2"]) == 1
    assert "figure 2: the detector found 2 candidate(s)" in capsys.readouterr().err
