"""eval success: ground truth as predictions, results files, models (ONNX, torch), parallel = serial, the sweep
runner with its resumability and Table 2, the selector, clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from amateur_drawings.cli.main import main
from amateur_drawings.coco import load_coco
from amateur_drawings.coco.masks import mask_to_rle
from amateur_drawings.coco.evaluation import EvaluationError
from amateur_drawings.segment.selector import IMAGE_PROCESSING, MASKRCNN, select_mask
from eval.success.run import evaluate_run, load_records
from eval.success.sweep import evaluate_sweep
from eval.tables import SUCCESS_KEYS, read_success


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> dict:
    """8 synthetic 128-px photos (one has two figures) and their COCO file."""
    from amateur_drawings.synth import SynthConfig, write_dataset

    root = tmp_path_factory.mktemp("success_data")
    config = SynthConfig.model_validate({"photo": {"image_long_side_px": 128}})
    annotations = write_dataset(root / "data", 8, seed=3, config=config, progress=False)
    return {"annotations": annotations, "images": root / "data" / "images", "dataset": load_coco(annotations),
            "root": root}


@pytest.fixture(scope="module")
def gt_run(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("gt_run")
    return evaluate_run(out, data["annotations"], data["images"], detector="gt", pose="gt")


def _joint_distance_to_mask(mask: np.ndarray, x: float, y: float) -> float:
    ys, xs = np.nonzero(mask)
    return float(np.min(np.hypot(xs + 0.5 - x, ys + 0.5 - y)))


def test_ground_truth_succeeds_except_where_the_criteria_legitimately_fail(data, gt_run):
    from eval.criteria import figure_size_px

    rates = gt_run.summary["rates"]
    figures = sum(1 for i in data["dataset"].iter_images() for a in data["dataset"].annotations_for(i.id)
                  if not a.iscrowd)
    assert gt_run.summary["num_figures"] == figures > len(data["dataset"]) - 1
    assert rates["detection"] == 1.0
    for record in gt_run.records:
        # The GT mask judged against itself only fails for a GT that is itself several pieces or holed.
        assert set(record["segmentation"]["maskrcnn"]["reasons"]) <= {"multiple_polygons", "interior_holes"}
        assert record["segmentation"]["maskrcnn"]["iou"] == 1.0
        # A GT joint fails only where it is labelled off its own mask, beyond the tolerance.
        annotation = next(a for a in data["dataset"].annotations_for(record["image_id"])
                          if a.id == record["annotation_id"])
        image = data["dataset"].image(record["image_id"])
        mask = annotation.mask(image.height, image.width)
        for reason in record["pose"]["reasons"]:
            joint = reason.removesuffix("_off")
            from amateur_drawings.coco.schema import KEYPOINT_NAMES

            x, y, _ = annotation.keypoints[KEYPOINT_NAMES.index(joint)]
            assert _joint_distance_to_mask(mask, x, y) > 0.03 * figure_size_px(mask) - 1
    assert rates["all_stages_maskrcnn"] >= 0.75


def test_records_carry_reasons_attributes_and_the_files_are_written(gt_run):
    record = gt_run.records[0]
    assert {"schema", "style"} <= set(record["attributes"])
    assert set(record["segmentation"]) == {"maskrcnn", "image_processing", "selector"}
    assert record["segmentation"]["selector"]["choice"] in (MASKRCNN, IMAGE_PROCESSING)
    assert isinstance(record["segmentation"]["image_processing"]["reasons"], list)
    assert "schema" in gt_run.summary["by_attribute"]
    success = json.loads(gt_run.paths["success"].read_text())
    assert set(success["rates"]) == set(SUCCESS_KEYS)
    assert set(success["selector_rates"]) == {"segmentation_selector", "all_stages_selector"}
    evaluation, records = load_records(gt_run.paths["records"].parent)
    assert records == gt_run.records and evaluation["evaluation_id"] == success["evaluation_id"]
    assert "| segmentation |" in gt_run.paths["report"].read_text()


def test_parallel_matches_serial(data, gt_run, tmp_path):
    parallel = evaluate_run(tmp_path, data["annotations"], data["images"], detector="gt", pose="gt", workers=2)
    assert parallel.records == gt_run.records
    assert parallel.summary == gt_run.summary


def test_a_results_file_of_the_ground_truth_scores_like_ground_truth(data, gt_run, tmp_path):
    results = []
    for image in data["dataset"].iter_images():
        for annotation in data["dataset"].annotations_for(image.id):
            results.append({"image_id": image.id, "category_id": 1, "score": 1.0,
                            "bbox": annotation.bbox_xywh.tolist(),
                            "segmentation": mask_to_rle(annotation.mask(image.height, image.width)),
                            "keypoints": annotation.keypoints.reshape(-1).tolist()})
    path = tmp_path / "results.json"
    path.write_text(json.dumps(results))
    run = evaluate_run(tmp_path / "out", data["annotations"], data["images"], results=path)
    assert run.summary["rates"] == gt_run.summary["rates"]


def test_a_split_restricts_the_images_and_masks_through_a_grid_are_worse(data, tmp_path):
    from amateur_drawings.dataset_tools.splits import SplitConfig, make_splits, write_splits

    write_splits(make_splits(data["dataset"].image_ids, SplitConfig(val_size=3, pool_size=5, train_sizes=(2,))),
                 tmp_path / "splits")
    run = evaluate_run(tmp_path / "out", data["annotations"], data["images"], detector="gt-mask28", pose="gt",
                       image_ids=tmp_path / "splits" / "val.json")
    assert run.summary["num_images"] == 3
    ious = [r["segmentation"]["maskrcnn"]["iou"] for r in run.records]
    # A 28 x 28 grid loses detail (a blocky figure can come through whole).
    assert all(0.5 < iou <= 1.0 for iou in ious) and min(ious) < 1.0


def test_onnx_detector_and_torch_pose_run_top_down(data, tmp_path):
    from test_coco_map import _contract_detector
    from training.models import PoseConfig, build_pose_model, save_model_checkpoint

    detector = tmp_path / "detector.onnx"
    _contract_detector(detector)
    config = PoseConfig(backbone="resnet18", input_size_wh=(64, 96))
    pose = save_model_checkpoint(tmp_path / "pose.pth", build_pose_model(config), "pose", config, "test")
    run = evaluate_run(tmp_path / "out", data["annotations"], data["images"], detector=detector, pose=pose,
                       image_ids=[1, 2])
    for record in run.records:
        assert record["detection"]["box"] is None or record["detection"]["box"] == [4.0, 6.0, 40.0, 70.0]
        assert len(record["pose"]["keypoints"] or []) in (0, 51)
    assert 0.0 <= run.summary["rates"]["all_stages_selector"] <= 1.0
    with pytest.raises(EvaluationError, match="pose.pth: a pose checkpoint, not a detector"):
        evaluate_run(tmp_path / "out2", data["annotations"], data["images"], detector=pose, pose=pose)


def test_bad_inputs_are_clear_errors(data, tmp_path, capsys):
    with pytest.raises(EvaluationError, match="missing.pth: model file not found"):
        evaluate_run(tmp_path, data["annotations"], data["images"], detector=tmp_path / "missing.pth")
    with pytest.raises(EvaluationError, match="give a detector"):
        evaluate_run(tmp_path, data["annotations"], data["images"])
    with pytest.raises(EvaluationError, match="image_ids: 1 id"):
        evaluate_run(tmp_path, data["annotations"], data["images"], detector="gt", image_ids=[1, 999])
    bad = tmp_path / "bad_results.json"
    bad.write_text(json.dumps([{"image_id": 1, "category_id": 1, "score": 1.0, "bbox": [1, 2]}]))
    with pytest.raises(EvaluationError, match=r"bad_results.json: result 0: bbox must be \[x, y, w, h\]"):
        evaluate_run(tmp_path, data["annotations"], data["images"], results=bad)
    bad.write_text(json.dumps([{"image_id": 1, "score": 1.0, "bbox": [1, 2, 3, 4]}]))
    with pytest.raises(EvaluationError, match="result 0: missing 'category_id'"):
        evaluate_run(tmp_path, data["annotations"], data["images"], results=bad)
    code = main(["eval", "success", str(data["annotations"]), "--images", str(data["images"]),
                 "--results", str(tmp_path / "nope.json"), "--out", str(tmp_path / "o")])
    assert code != 0
    err = capsys.readouterr().err
    assert "nope.json: results file not found" in err and "Traceback" not in err


def test_cli_writes_the_success_files(data, tmp_path, capsys):
    out = tmp_path / "cli"
    assert main(["eval", "success", str(data["annotations"]), "--images", str(data["images"]), "--detector", "gt",
                 "--pose", "gt", "--out", str(out), "--workers", "2"]) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert printed["rates"]["detection"] == 1.0
    assert (out / "success.json").is_file() and (out / "config.resolved.yaml").is_file()


# --- the sweep ------------------------------------------------------------------------------------------------------


def test_sweep_runs_are_evaluated_once_and_fill_table_2(data, tmp_path, capsys):
    from amateur_drawings.dataset_tools.splits import SPLIT_FORMAT
    from training.models import PoseConfig, build_pose_model, save_model_checkpoint

    sweep = tmp_path / "sweep"
    config = PoseConfig(backbone="resnet18", input_size_wh=(64, 96))
    model = build_pose_model(config)
    for size in (2, 5):
        run_dir = sweep / "pose" / f"size_{size}" / "seed_0"
        run_dir.mkdir(parents=True)
        save_model_checkpoint(run_dir / "best.pth", model, "pose", config, "test")
        (run_dir / "results.json").write_text(json.dumps({"best_metrics": {"keypoints_mAP": 0.1}}))
    split = tmp_path / "val.json"  # the sweep's val split, as a manifest (the CLI takes a file)
    split.write_text(json.dumps({"format": SPLIT_FORMAT, "name": "val", "image_ids": [1, 2, 3]}))
    report = evaluate_sweep(sweep, data["annotations"], data["images"], image_ids=split, workers=1)
    assert [(r["train_set"], r["status"]) for r in report] == [("size_2", "evaluated"), ("size_5", "evaluated")]
    success = json.loads((sweep / "success" / "size_2" / "seed_0" / "success.json").read_text())
    assert set(success["rates"]) == {"pose"} and success["ground_truth_stands_in_for"] == ["detector"]
    rows = read_success(sweep)
    assert [(row["train_set"], set(row) - {"train_set", "seed"}) for row in rows] == [("2", {"pose"}), ("5", {"pose"})]
    again = evaluate_sweep(sweep, data["annotations"], data["images"], image_ids=split)
    assert [r["status"] for r in again] == ["up to date", "up to date"]
    assert main(["eval", "success-sweep", str(sweep), "--annotations", str(data["annotations"]), "--images",
                 str(data["images"]), "--split", str(split)]) == 0
    assert [r["status"] for r in json.loads(capsys.readouterr().out.strip().splitlines()[-1])] == ["up to date"] * 2
    # A retrained checkpoint makes its run stale.
    save_model_checkpoint(sweep / "pose" / "size_5" / "seed_0" / "best.pth", model, "pose", config, "test2")
    third = evaluate_sweep(sweep, data["annotations"], data["images"], image_ids=split)
    assert [r["status"] for r in third] == ["up to date", "evaluated"]
    from eval.tables import write_tables

    files = write_tables(sweep)
    table2 = Path(files["table2_md"]).read_text()
    assert "not evaluated" in table2  # detection and segmentation: no detector was trained
    assert "| 2 |" in table2 and "| 5 |" in table2


def test_missing_sweep_dir_is_an_error(tmp_path):
    with pytest.raises(EvaluationError, match="sweep folder not found"):
        evaluate_sweep(tmp_path / "none")


# --- the selector ---------------------------------------------------------------------------------------------------


def _figure_mask() -> np.ndarray:
    mask = np.zeros((100, 60), bool)
    mask[10:90, 20:40] = True  # torso and legs
    mask[20:26, 5:55] = True  # arms
    return mask


def test_selector_keeps_a_tight_image_processing_mask_and_rejects_a_leaking_one():
    mask = _figure_mask()
    box = (5, 10, 55, 90)
    keypoints = np.zeros((17, 3))
    keypoints[[0, 5, 6, 9, 10, 11, 12, 15, 16]] = [[30, 15, 1], [22, 22, 1], [38, 22, 1], [7, 23, 1], [53, 23, 1],
                                                   [25, 50, 1], [35, 50, 1], [25, 85, 1], [35, 85, 1]]
    blob = mask.copy()
    blob[26:40, 10:50] = True  # Mask R-CNN: arms fused to the torso
    assert select_mask(mask, blob, box, keypoints)[0] == IMAGE_PROCESSING
    leaking = mask.copy()
    leaking[40:90, 0:60] = True  # the flood took the background between the legs and beside them
    assert select_mask(leaking, mask, box, keypoints)[0] == MASKRCNN
    pieces = mask.copy()
    pieces[20:26, 14:20] = False  # Mask R-CNN: the left arm cut off at the grid
    assert select_mask(mask, pieces, box, keypoints)[0] == IMAGE_PROCESSING
    lost_arm = mask.copy()
    lost_arm[20:26, 5:20] = False  # image processing: an arm flooded away, its wrist off the mask
    choice, why, _ = select_mask(lost_arm, mask, box, keypoints)
    assert choice == MASKRCNN and "joints" in why
    assert select_mask(mask, None, box, keypoints)[0] == IMAGE_PROCESSING
    assert select_mask(np.zeros_like(mask), mask, box, keypoints)[0] == MASKRCNN


def test_judging_in_a_window_equals_the_full_frame(data, gt_run):
    """The speed-up of judging masks inside their window changes no reason (image-processing masks, GT masks)."""
    from amateur_drawings.coco.masks import rle_to_mask
    from eval.criteria import SuccessCriteria, segmentation_failures

    checked = 0
    for record in gt_run.records:
        annotation = next(a for a in data["dataset"].annotations_for(record["image_id"])
                          if a.id == record["annotation_id"])
        image = data["dataset"].image(record["image_id"])
        gt = annotation.mask(image.height, image.width)
        for choice in ("image_processing", "maskrcnn"):
            judged = record["segmentation"][choice]
            full = segmentation_failures(rle_to_mask(judged["rle"]), gt, annotation.keypoints,
                                         SuccessCriteria().segmentation)
            assert full == judged["reasons"]
            checked += 1
    assert checked >= 16


def test_a_missing_image_is_a_recorded_failure(data, tmp_path):
    import shutil

    images = tmp_path / "images"
    shutil.copytree(data["images"], images)
    first = data["dataset"].image(1)
    (images / first.file_name).unlink()
    run = evaluate_run(tmp_path / "out", data["annotations"], images, detector="gt", pose="gt", image_ids=[1, 2])
    broken = [r for r in run.records if r["image_id"] == 1]
    assert broken and all(r["detection"]["reasons"][0].startswith("image_error:") for r in broken)
    assert all(not r["all_stages"]["selector"] for r in broken)
    assert any(r["detection"]["success"] for r in run.records if r["image_id"] == 2)
