"""The paper-size models run: the paper's detector and pose configs, at their full input sizes, train two steps on
CPU, export to ONNX with the parity check, and animate a photo through ``animate PHOTO``.

Sized for the suite (CI: ``pytest -n 2`` on 2 cores, each worker one thread):

- Detector: ``configs/train/maskrcnn_r50_paper.yaml`` as the paper trains it, ResNet-50 FPN at ``min_size`` 800 /
  ``max_size`` 1333 (the 128-px test photos are resized to 800 px a short side by the data pipeline, as any photo
  is), **trunk frozen**. No COCO weights file ships and nothing is downloaded, so the test writes the weights file
  the config names: a random Mask R-CNN whose trunk BN statistics were measured on the test photos (a frozen random
  trunk with identity BN statistics gives non-finite losses; with measured ones its activations stay normalised).
  Freezing is what makes the full size fit: no trunk activation is kept for a backward pass. A batch of one image
  (the paper: 8), two steps; validation on one image. At inference the detector keeps at most 10 detections
  (``box_detections_per_img``; the paper's 100 would run the 256-channel mask head on up to 100 boxes in each of
  the eight inference passes, about 1.1 GFLOP a box, as much as the trunk); the graph is otherwise the paper's.
- Pose: ``configs/train/pose_r50_paper.yaml``, ResNet-50 at 192 x 256, random initialisation (the trunk trains,
  as in the paper), a batch of two crops, no accumulation (the paper: 64 x 8), two steps.
- ``animate PHOTO`` with both exports (``--segmentation auto``). Random weights box at random: on the 128-px test
  photos a few pixels each, some under a pixel wide (the run that chose a 1 x 1 px box and stopped with "crop ...
  leaves no image" is why the photo path now skips degenerate boxes and candidates whose crop segments no figure,
  :mod:`amateur_drawings.inference.figure`). The photos are tried in order until one animates; the others must stop
  with the one-line "the detector found no figure". Deterministic: the weights file from ``torch.manual_seed(0)``, the
  trainer's seed from the config.

Measured (``/usr/bin/time -v``, one thread, docs/results/benchmarks.md "Paper-size models"): the figures there.
The 2-process ``torchrun`` check of the paper configs is ``bench/paper_ddp_check.py`` (a script, not a test: two
processes of ResNet-50 at full size do not fit the suite's budget beside the other worker).
"""

from __future__ import annotations

import gc
import json
from pathlib import Path

import pytest
import torch

from amateur_drawings.cli.main import main

CONFIGS = Path(__file__).resolve().parents[2] / "configs" / "train"
#: Two steps, one validation pass (the last step), one thread (CI runs two test workers on two cores).
TWO_STEPS = ["data.accumulation_steps=1", "data.num_workers=0", "schedule.max_iterations=2",
             "schedule.warmup_iterations=0", "schedule.step_epochs=[]", "schedule.step_iterations=[]",
             "checkpoint.interval_iterations=2", "evaluation.interval_epochs=0", "threads=1"]


def _one_image_val_split(splits_dir: Path, out: Path) -> Path:
    record = json.loads((splits_dir / "val.json").read_text())
    record["image_ids"] = record["image_ids"][:1]
    out.write_text(json.dumps(record))
    return out


def _trunk_statistics_weights(images_dir: Path, out: Path) -> str:
    """A Mask R-CNN state dict in torchvision's format (what ``task.model.weights`` reads): random weights, the
    trunk's BN running statistics measured on the test photos at the model's input size; returns its sha256."""
    import numpy as np
    from PIL import Image

    from training.models import DetectorConfig, build_detector
    from training.models.trunks import measure_batch_norm_statistics
    from training.weights import file_sha256

    torch.manual_seed(0)
    model = build_detector(DetectorConfig(backbone="resnet50", freeze_trunk=False, min_size=800, max_size=1333))
    photo = np.array(Image.open(sorted(images_dir.iterdir())[0]).convert("RGB"))
    with torch.no_grad():  # one photo at the model's input size
        resized = model.transform([torch.from_numpy(photo).permute(2, 0, 1).float() / 255])[0].tensors
    measure_batch_norm_statistics(model.backbone.body, [resized])
    torch.save(model.state_dict(), out)
    del model
    gc.collect()
    return file_sha256(out)


def test_paper_models_train_two_steps_export_with_parity_and_animate_a_photo(synthetic_data, tmp_path, capsys):
    from training.export import export_checkpoint

    data = [f"data.annotations={synthetic_data['annotations']}", f"data.images_dir={synthetic_data['images_dir']}",
            f"data.splits_dir={synthetic_data['splits_dir']}", "data.train_size=2",
            f"data.val_split={_one_image_val_split(synthetic_data['splits_dir'], tmp_path / 'val_1.json')}"]
    weights = tmp_path / "maskrcnn_r50_random_trunk_statistics.pth"
    sha256 = _trunk_statistics_weights(Path(synthetic_data["images_dir"]), weights)
    runs = {"detector": (CONFIGS / "maskrcnn_r50_paper.yaml",
                         ["data.batch_size=1", "data.val_batch_size=1", f"task.model.weights.path={weights}",
                          f"task.model.weights.sha256={sha256[:16]}", "task.model.box_detections_per_img=10"]),
            "pose": (CONFIGS / "pose_r50_paper.yaml",
                     ["data.batch_size=2", "data.val_batch_size=4", "task.model.backbone_weights=null"])}
    models = {}
    for task, (config, overrides) in runs.items():
        work_dir = tmp_path / task
        assert main(["train", str(config), "--work-dir", str(work_dir), "--no-progress",
                     "--set", *data, *TWO_STEPS, *overrides]) == 0
        resolved = (work_dir / "config.resolved.yaml").read_text()
        results = json.loads((work_dir / "results.json").read_text())
        assert results["status"] == "finished" and results["iteration"] == 2, results
        records = [json.loads(line) for line in (work_dir / "metrics.jsonl").read_text().splitlines()]
        train_losses = [r["loss"] for r in records if r["kind"] == "train"]
        assert train_losses and all(torch.isfinite(torch.tensor(train_losses)))
        if task == "detector":  # the paper's architecture and input size, its trunk frozen as the paper's
            assert "backbone: resnet50" in resolved and "freeze_trunk: true" in resolved
            assert "min_size: 800" in resolved and "max_size: 1333" in resolved
        else:
            assert "backbone: resnet50" in resolved and "- 192\n" in resolved and "- 256\n" in resolved
        out = tmp_path / "models" / f"{task}.onnx"
        report = export_checkpoint(work_dir / "best.pth", out)
        assert report["passed"], report["failures"]
        models[task] = out
        gc.collect()
    detector_report = json.loads((tmp_path / "models" / "detector.onnx.parity.json").read_text())
    assert len(detector_report["images"]) == 2 and detector_report["total_detections"] > 0

    # Both exported models through the torch-free photo path. A detector of random weights boxes at random (a few
    # pixels of a 128-px photo each, most on blank paper): the photo path skips boxes under MIN_FIGURE_SIDE_PX and
    # candidates whose crop segments no figure, and with --segmentation auto takes the detector's own mask where the
    # image-processing one finds none. The test photos are tried in order until one animates; each that does not
    # must end with the one-line "no figure" error (exit 1), never a traceback.
    refusals = []
    for photo in sorted(Path(synthetic_data["images_dir"]).glob("*.jpg")):
        gif = tmp_path / f"paper_{photo.stem}.gif"
        capsys.readouterr()
        code = main(["animate", str(photo), "--detector", str(models["detector"]), "--pose", str(models["pose"]),
                     "--segmentation", "auto", "--motion", "dab", "--out", str(gif), "--max-frames", "3",
                     "--max-size", "160", "--json"])
        captured = capsys.readouterr()
        if code == 0:
            summary = json.loads(captured.out)
            assert gif.stat().st_size > 0 and summary["frames"] == 3 and summary["detections"] >= 1
            break
        error = captured.err.strip()
        assert code == 1 and error.startswith(f"error: {photo}: ") and "\n" not in error, error
        assert "the detector found no figure" in error, error
        refusals.append(error)
    else:
        pytest.fail(f"no test photo animates with the paper-size models: {refusals}")
