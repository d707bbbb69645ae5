"""`eval success` and `animate` run a model the same way: the same photo gives the same box, mask and joints through
both, with the photo above the detector's 1,000 px long side so the resize and the mapping back are on the path."""

from __future__ import annotations

import numpy as np
import pytest

from amateur_drawings.coco.masks import rle_to_mask


@pytest.fixture(scope="module")
def models_and_data(tmp_path_factory):
    from amateur_drawings.coco import load_coco
    from amateur_drawings.datasets import load_dataset_image
    from amateur_drawings.synth import SynthConfig, write_dataset
    from test_coco_map import _contract_detector
    from training.export import export_pose, synthetic_pose_crops
    from training.models import PoseConfig, build_pose_model

    root = tmp_path_factory.mktemp("paths")
    # One figure per photo: the stand-in detector boxes one figure.
    config = SynthConfig.model_validate({"photo": {"image_long_side_px": 1200}, "figure": {"second_figure_prob": 0.0}})
    annotations = write_dataset(root / "data", 4, seed=5, config=config, progress=False)
    dataset = load_coco(annotations)

    def dark_ink(image_id: int) -> int:  # the stand-in's mask is the pixels whose red channel is dark
        record, annotation = dataset.image(image_id), dataset.annotations_for(image_id)[0]
        pixels = load_dataset_image(dataset, root / "data" / "images", image_id)
        return int(((pixels[..., 0] < 100) & annotation.mask(record.height, record.width)).sum())

    image = dataset.image(max(dataset.image_ids, key=dark_ink))
    # One figure box, given in the detector's 1,000 px frame; its mask: the dark pixels the detector sees.
    to_copy = 1000 / max(image.width, image.height)
    detector = root / "detector.onnx"
    _contract_detector(detector, [v * to_copy for v in dataset.annotations_for(image.id)[0].bbox_xyxy])
    pose_config = PoseConfig(backbone="resnet18", trunk_width=8, deconv_channels=16, input_size_wh=(64, 96))
    pose = root / "pose.onnx"
    export_pose(build_pose_model(pose_config), pose, synthetic_pose_crops(2, pose_config.input_size_wh), "test")
    return {"annotations": annotations, "images": root / "data" / "images", "detector": detector, "pose": pose,
            "root": root, "image_id": image.id}


def test_eval_success_and_animate_see_the_same_box_mask_and_joints(models_and_data):
    from amateur_drawings.animate.pipeline import _detector_mask, character_from_photo, load_detector, load_pose
    from amateur_drawings.coco import load_coco
    from amateur_drawings.datasets import load_dataset_image
    from eval.success.run import evaluate_run

    data = models_and_data
    run = evaluate_run(data["root"] / "success", data["annotations"], data["images"], detector=data["detector"],
                       pose=data["pose"], image_ids=[data["image_id"]])
    assert run.records
    dataset = load_coco(data["annotations"])
    detector, pose = load_detector(data["detector"]), load_pose(data["pose"])
    for record in run.records:
        image = load_dataset_image(dataset, data["images"], record["image_id"])
        assert max(image.shape[:2]) > 1000  # the detector gets a resized copy on both paths
        photo = character_from_photo(image, detector, pose, segmentation="maskrcnn")
        # animate's detected box (before its mask refines it, issue 20) is eval success's; the same predictor
        # on that box gives eval success's joints, and the detector's mask inside it is eval success's mask.
        x, y, w, h = photo.detected_box_xywh
        np.testing.assert_allclose(record["detection"]["box"], [x, y, x + w, y + h], atol=1e-3)
        np.testing.assert_allclose(np.reshape(record["pose"]["keypoints"], (17, 3)),
                                   pose(image, photo.detected_box_xywh), atol=1e-3)
        np.testing.assert_allclose(pose(image, photo.bbox_xywh), photo.keypoints, atol=1e-3)
        eval_mask = rle_to_mask(record["segmentation"]["maskrcnn"]["rle"])
        animate_mask = _detector_mask(detector(image).mask(0), photo.detected_box_xywh)
        assert eval_mask.any() and np.array_equal(eval_mask, animate_mask)
