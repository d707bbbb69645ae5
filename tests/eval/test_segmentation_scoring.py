"""Tests of eval.segmentation_scoring and `amateur-drawings eval segmentation` on a small synthetic set."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from amateur_drawings.cli.main import main
from amateur_drawings.coco import load_coco
from amateur_drawings.segment.image_processing import save_mask_png
from amateur_drawings.synth import write_dataset
from eval.segmentation_scoring import BASELINE_NAME, load_method, score_segmentation

NUM_IMAGES = 6


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory) -> tuple[Path, Path]:
    """``(annotations.json, images dir)`` of a 6-image synthetic set."""
    out = tmp_path_factory.mktemp("synth")
    annotations = write_dataset(out, NUM_IMAGES, seed=3, progress=False)
    return annotations, out / "images"


@pytest.fixture(scope="module")
def gt_masks_dir(synthetic, tmp_path_factory) -> Path:
    """The ground-truth masks written as ``<annotation id>.png``: a perfect "method"."""
    annotations, _ = synthetic
    folder = tmp_path_factory.mktemp("gt_masks")
    dataset = load_coco(annotations)
    for record in dataset.iter_images():
        for row in dataset.annotation_rows(record.id):
            annotation = dataset.annotation_at(int(row))
            save_mask_png(folder / f"{annotation.id}.png", annotation.mask(record.height, record.width))
    return folder


def test_ground_truth_masks_score_full_success(synthetic, gt_masks_dir) -> None:
    annotations, images = synthetic
    scores = score_segmentation(annotations, images, masks_dir=gt_masks_dir)
    overall = scores.summary["overall"]
    assert scores.summary["figures"] >= NUM_IMAGES
    assert overall["method"]["success_rate"] == 1.0
    assert overall["method"]["mean_iou"] == pytest.approx(1.0)
    assert overall["method"]["mean_boundary_f"] == pytest.approx(1.0)
    # The baseline, scored alongside, is an imperfect method on the same figures.
    assert overall[BASELINE_NAME]["figures"] == scores.summary["figures"]
    assert overall[BASELINE_NAME]["mean_iou"] < 1.0


def test_missing_mask_file_is_a_recorded_failure(synthetic, tmp_path) -> None:
    annotations, images = synthetic
    scores = score_segmentation(annotations, images, masks_dir=tmp_path)
    assert all(f["method"]["reasons"][0].startswith("method_error: missing mask file") for f in scores.figures)


@pytest.mark.parametrize(("method", "message"), [
    ("eval_methods:crash", "RuntimeError: boom"),
    ("eval_methods:wrong_shape", "ValueError: returned shape (3, 3)"),
    ("eval_methods:wrong_dtype", "ValueError: returned dtype float32"),
])
def test_broken_method_is_recorded_not_fatal(synthetic, method: str, message: str) -> None:
    annotations, images = synthetic
    scores = score_segmentation(annotations, images, method=method)
    assert scores.figures and all(not f["method"]["success"] for f in scores.figures)
    for f in scores.figures:
        assert len(f["method"]["reasons"]) == 1 and f["method"]["reasons"][0].startswith(f"method_error: {message}")
    assert scores.summary["overall"]["method"]["reasons"] == {"method_error": len(scores.figures)}
    # The baseline is still scored on every figure.
    assert all(f[BASELINE_NAME]["rle"] is not None for f in scores.figures)


def test_parallel_run_matches_serial_and_survives_crashes(synthetic) -> None:
    annotations, images = synthetic
    serial = score_segmentation(annotations, images, method="eval_methods:crash_on_odd_width", workers=1)
    parallel = score_segmentation(annotations, images, method="eval_methods:crash_on_odd_width", workers=2)
    assert json.dumps(serial.figures, sort_keys=True) == json.dumps(parallel.figures, sort_keys=True)
    assert serial.summary == parallel.summary
    errors = [f for f in serial.figures if f["method"]["reasons"] == ["method_error: ValueError: odd"]]
    assert 0 < len(errors) <= len(serial.figures)


def test_bad_method_path_is_an_error() -> None:
    with pytest.raises(Exception, match="module:function"):
        load_method("no_colon_here")
    with pytest.raises(Exception, match="cannot import"):
        load_method("no_such_module_xyz:segment")


def test_cli_writes_both_reports(synthetic, tmp_path, capsys) -> None:
    annotations, images = synthetic
    out = tmp_path / "report"
    code = main(["eval", "segmentation", str(annotations), "--images", str(images), "--method",
                 "eval_methods:crash", "--out", str(out), "--workers", "2", "--worst", "3"])
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["success_rate"] == 0.0 and 0.0 < printed["baseline_mean_iou"] < 1.0
    markdown = (out / "report.md").read_text()
    page = (out / "report.html").read_text()
    assert "42.4%" in markdown and "24.7%" in markdown and "method_error" in markdown
    assert "| schema |" in markdown and "| style |" in markdown and "| failure_modes.open_outline |" in markdown
    assert "Ground truth: the synthetic generator's exact masks." in markdown and "Circular" not in markdown
    assert page.count("data:image/png;base64,") == 2 * 3  # method and baseline panels of the 3 worst cases
    assert "<script src" not in page and "http://" not in page and "https://" not in page  # self-contained
    summary = json.loads((out / "summary.json").read_text())
    assert summary["overall"][BASELINE_NAME]["figures"] == summary["figures"]
    assert (out / "config.resolved.yaml").is_file()
    assert len((out / "figures.jsonl").read_text().splitlines()) == summary["figures"]


def test_cli_baseline_only_and_bad_method(synthetic, tmp_path, capsys) -> None:
    annotations, images = synthetic
    assert main(["eval", "segmentation", str(annotations), "--images", str(images), "--out", str(tmp_path / "b"),
                 "--set", "segmentation.min_iou=0.0", "segmentation.min_boundary_f=0.0"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["success_rate"] == printed["baseline_success_rate"]
    assert main(["eval", "segmentation", str(annotations), "--images", str(images), "--method", "nope_xyz:f",
                 "--out", str(tmp_path / "c")]) == 1
    assert "cannot import" in capsys.readouterr().err


def test_a_method_module_in_the_working_directory_is_found(synthetic, tmp_path, monkeypatch) -> None:
    """`--method my_method:segment` from the folder holding my_method.py, as a user would run it, in workers too."""
    import sys

    (tmp_path / "my_local_method.py").write_text(
        "import numpy as np\n\ndef segment(crop, bbox, keypoints=None):\n    return np.ones(crop.shape[:2], bool)\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    annotations, images = synthetic
    scores = score_segmentation(annotations, images, method="my_local_method:segment", workers=2)
    assert scores.summary["figures"] > 0
    assert all("includes_background" in f["method"]["reasons"] for f in scores.figures)  # the whole crop


def test_the_reference_characters_say_their_masks_are_the_baselines_own(sample_data_dir, tmp_path, capsys) -> None:
    """Scoring the image-processing baseline on the masks it made is circular: the report and the command say so,
    and a file without per-figure attributes prints no empty "By attribute" table."""
    characters = tmp_path / "characters.json"
    assert main(["data", "from-characters", str(sample_data_dir / "characters"), "--out", str(characters)]) == 0
    capsys.readouterr()
    out = tmp_path / "scores"
    assert main(["eval", "segmentation", str(characters), "--images", str(sample_data_dir / "characters"),
                 "--out", str(out)]) == 0
    captured = capsys.readouterr()
    printed = json.loads(captured.out)
    assert "reference pipeline's image-processing segmentation" in printed["ground_truth"]
    assert "warning:" in captured.err and "against its own output" in captured.err
    markdown = (out / "report.md").read_text()
    assert "Ground truth: mask.png of AnimatedDrawings character folders" in markdown
    assert "**Circular:**" in markdown and "## By attribute" not in markdown
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ground_truth"]["circular"] is True and summary["by_attribute"] == {}
