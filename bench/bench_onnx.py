"""Benchmark: onnxruntime (the exported models) against torch eager inference, for the detector and the pose model.

Baseline: the torch model in eval mode under ``torch.no_grad()``. Ours: the ONNX file :mod:`training.export` writes,
run by onnxruntime's CPU provider with as many intra-op threads as torch uses; for the pose model also its dynamic
INT8 copy. Models are randomly initialised (timing does not depend on the weights); the detector keeps every box
(score threshold 0) up to ``--detections`` so both runtimes do the same RoI and mask work. Inputs are synthetic
drawings; every export runs its parity check first, so the models timed are known to agree.

Run: ``python bench/bench_onnx.py [--repeats N] [--threads T] [--detector-backbone resnet18] [--min-size 128]
[--pose-backbone resnet18] [--pose-size 96x128] [--pose-batch 8]``; ``--paper`` uses the paper's sizes (R50,
800 px, 192x256). Prints milliseconds per call (median), the ratio baseline / ours, threads, OMP_WAIT_POLICY and
machine load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import onnxruntime
import torch

from training.export import (
    export_detector,
    export_pose,
    int8_path,
    quantize_int8,
    synthetic_detector_images,
    synthetic_pose_crops,
)
from training.models import DetectorConfig, PoseConfig, build_detector, build_pose_model


def _median_ms(run, repeats: int) -> float:
    run()  # warm-up: first-call allocations, ORT's graph optimisations
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return 1000.0 * statistics.median(times)


def _session(path: Path, threads: int) -> onnxruntime.InferenceSession:
    from amateur_drawings.inference import onnx_session

    return onnx_session(path, threads=threads)


def _row(name: str, shape: str, baseline_ms: float, ours_ms: float) -> None:
    print(f"{name:28s} {shape:>16s} {baseline_ms:12.1f} {ours_ms:9.1f} {baseline_ms / ours_ms:7.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None, help="torch and ORT intra-op threads (default: torch's)")
    parser.add_argument("--detector-backbone", default="resnet18",
                        choices=["resnet18", "resnet50", "mobilenet_v3_large"])
    parser.add_argument("--min-size", type=int, default=128, help="detector min_size (max_size = 1.25 x)")
    parser.add_argument("--detections", type=int, default=20, help="detector box_detections_per_img")
    parser.add_argument("--pose-backbone", default="resnet18", choices=["resnet18", "resnet34", "resnet50"])
    parser.add_argument("--pose-size", default="96x128", help="pose input WxH")
    parser.add_argument("--pose-batch", type=int, default=8)
    parser.add_argument("--paper", action="store_true", help="paper sizes: R50 detector at 800 px, R50 pose 192x256")
    parser.add_argument("--sweep-cpu", action="store_true",
                        help="the CPU sweep's models: configs/_base_/models/maskrcnn_r18w16_cpu.yaml, "
                        "pose_r18w32_cpu.yaml")
    args = parser.parse_args()
    if args.paper:
        args.detector_backbone, args.min_size = "resnet50", 800
        args.pose_backbone, args.pose_size = "resnet50", "192x256"
    if args.threads:
        torch.set_num_threads(args.threads)
    threads = torch.get_num_threads()
    pose_wh = tuple(int(v) for v in args.pose_size.lower().split("x"))

    print(f"torch {torch.__version__}, onnxruntime {onnxruntime.__version__}, os.cpu_count()={os.cpu_count()}")
    print(f"torch.get_num_threads()={threads}, ORT intra_op_num_threads={threads}, inter_op=1, "
          f"OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY', '(unset)')}, "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', '(unset)')}")
    print(f"load average before (1, 5, 15 min): {os.getloadavg()}")

    torch.manual_seed(0)
    detector_config = DetectorConfig(
        backbone=args.detector_backbone, freeze_trunk=False, min_size=args.min_size,
        max_size=int(args.min_size * 1.25), box_score_threshold=0.0, box_detections_per_img=args.detections,
    )
    pose_config = PoseConfig(backbone=args.pose_backbone, input_size_wh=pose_wh)
    long_side = max(128, int(args.min_size * 0.8))
    if args.sweep_cpu:
        from amateur_drawings.config import load_config

        models = Path(__file__).resolve().parents[1] / "configs" / "_base_" / "models"
        detector_config = load_config(models / "maskrcnn_r18w16_cpu.yaml", DetectorConfig).model.model_copy(
            update={"box_score_threshold": 0.0, "box_detections_per_img": args.detections})
        pose_config = load_config(models / "pose_r18w32_cpu.yaml", PoseConfig).model
        pose_wh, long_side = tuple(pose_config.input_size_wh), detector_config.max_size
        args.detector_backbone = f"{detector_config.backbone}w{detector_config.trunk_width}"
        args.pose_backbone = f"{pose_config.backbone}w{pose_config.trunk_width}"
    detector = build_detector(detector_config).eval()
    images = synthetic_detector_images(2, long_side_px=long_side)
    pose_model = build_pose_model(pose_config).eval()
    crops = synthetic_pose_crops(args.pose_batch, pose_wh)

    with tempfile.TemporaryDirectory() as scratch:
        detector_path, pose_path = Path(scratch) / "detector.onnx", Path(scratch) / "pose.onnx"
        export_detector(detector, detector_path, images, config_sha256="bench")
        export_pose(pose_model, pose_path, crops, config_sha256="bench")
        int8 = quantize_int8(pose_path, "pose", crops)
        detector_int8 = quantize_int8(detector_path, "detector", images)

        print(f"{'model':28s} {'input':>16s} {'baseline ms':>12s} {'ours ms':>9s} {'ratio':>7s}")
        session = _session(detector_path, threads)
        image = images[0]
        feed = {"image": image.numpy()}
        with torch.no_grad():
            baseline = _median_ms(lambda: detector([image]), args.repeats)
        ours = _median_ms(lambda: session.run(None, feed), args.repeats)
        _row(f"detector {args.detector_backbone} (ORT fp32)", "x".join(map(str, image.shape)), baseline, ours)
        if detector_int8["ok"]:
            session_int8 = _session(int8_path(detector_path), threads)
            ours_int8 = _median_ms(lambda: session_int8.run(None, feed), args.repeats)
            _row(f"detector {args.detector_backbone} (ORT int8)", "x".join(map(str, image.shape)), baseline, ours_int8)
            print(f"int8 detector: size {detector_int8['size_bytes'] / 1e6:.1f} MB vs "
                  f"{detector_int8['float_size_bytes'] / 1e6:.1f} MB (random weights: detections not comparable)")
        else:
            print(f"int8 detector: quantisation failed: {detector_int8['error']}")

        session = _session(pose_path, threads)
        feed = {"image": crops.numpy()}
        with torch.no_grad():
            baseline = _median_ms(lambda: pose_model(crops), args.repeats)
        ours = _median_ms(lambda: session.run(None, feed), args.repeats)
        _row(f"pose {args.pose_backbone} (ORT fp32)", "x".join(map(str, crops.shape)), baseline, ours)
        if int8["ok"]:
            session = _session(int8_path(pose_path), threads)
            ours_int8 = _median_ms(lambda: session.run(None, feed), args.repeats)
            _row(f"pose {args.pose_backbone} (ORT int8)", "x".join(map(str, crops.shape)), baseline, ours_int8)
            print(f"int8 pose: max |heatmap diff| {int8['max_abs_heatmap_diff']:.3g} of max |heatmap| "
                  f"{int8['reference_heatmap_max_abs']:.3g}; keypoints moved {int8['keypoints_moved_fraction']:.1%}, "
                  f"max {int8['max_keypoint_diff_px']:.1f} px (random weights: near-flat maps, so argmax moves "
                  f"say little about a trained model); size {int8['size_bytes'] / 1e6:.1f} MB vs "
                  f"{int8['float_size_bytes'] / 1e6:.1f} MB")
        else:
            print(f"int8 pose: quantisation failed: {int8['error']}")
    print(f"load average after (1, 5, 15 min): {os.getloadavg()}")


if __name__ == "__main__":
    main()
