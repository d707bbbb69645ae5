"""Benchmark: peak memory of the photo -> character path (load, detect, pose, segment, rig) by photo size, with
detection on the photo as it is (baseline: what `animate` did before) against detection on a copy resized to a
1,000 px long side (ours, :mod:`amateur_drawings.inference`), boxes and masks mapped back and the crop for
segmentation and pose taken from the full-resolution photo.

Each (photo, path) runs in its own subprocess and reports its peak resident memory
(``resource.getrusage(RUSAGE_SELF).ru_maxrss``), so one run's allocations do not hide another's. Photos are synthetic
drawings (the generator's, drawn at 1,024 px and scaled up) saved as JPEG at 12 MP (4000x3000), 48 MP (8064x6048,
a 48 MP phone sensor) and 99 MP (11500x8600, just under the image loader's 100 MP cap). Models: the CPU-scale
detector and pose architectures (``configs/_base_/models/maskrcnn_r18w16_cpu.yaml`` at ``models build``'s
224-288 px, ``configs/_base_/models/pose_r18w32_cpu.yaml``), randomly initialised and exported with their parity checks; the detector
keeps every box (score threshold 0) up to 20 a photo, so each path pastes 20 masks, as an untrained or an unsure
model does. The baseline is killed when its resident memory passes ``--baseline-limit-gb`` (default 6), so that a
photo it cannot handle does not take the machine's memory; such a run prints "over N GB".

Run: ``python bench/bench_photo_memory.py [--sizes 12,48,99] [--baseline-sizes 12,48,99] [--baseline-limit-gb 6]``.
Prints, per size, the baseline's and our peak RSS, the ratio, our time, threads and the machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SIZES_WH = {12: (4000, 3000), 48: (8064, 6048), 99: (11500, 8600)}


def _child(photo: str, detector: str, pose: str, long_side: int | None) -> None:
    from amateur_drawings.animate.pipeline import character_from_photo, load_detector, load_pose
    from amateur_drawings.images.load import load_image

    detector_model = load_detector(detector, detection_long_side_px=long_side)
    pose_model = load_pose(pose)
    before_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    start = time.perf_counter()
    image = load_image(photo)
    result = character_from_photo(image, detector_model, pose_model, segmentation="maskrcnn", source=photo)
    seconds = time.perf_counter() - start
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"peak_mb": peak_mb, "models_mb": before_mb, "seconds": seconds,
                      "detections": result.num_detections, "crop_wh": [int(v) for v in result.bbox_xywh[2:]]}))


def _make_models(folder: Path) -> tuple[Path, Path]:
    from training.export import export_detector, export_pose, synthetic_detector_images, synthetic_pose_crops
    from training.models import DetectorConfig, PoseConfig, build_detector, build_pose_model
    import torch

    from amateur_drawings.config import load_yaml_tree

    torch.manual_seed(0)  # the same random weights every run, so the same boxes and crop
    root = Path(__file__).resolve().parents[1] / "configs" / "_base_" / "models"
    def config(name: str) -> dict:
        return load_yaml_tree(root / name)  # the one YAML loader, `_base_` merged

    torch_detector = build_detector(DetectorConfig.model_validate(
        {**config("maskrcnn_r18w16_cpu.yaml"), "min_size": 224, "max_size": 288, "box_score_threshold": 0.0}))
    pose_config = PoseConfig.model_validate(config("pose_r18w32_cpu.yaml"))
    detector, pose = folder / "detector.onnx", folder / "pose.onnx"
    export_detector(torch_detector, detector, synthetic_detector_images(2, 256), "bench")
    export_pose(build_pose_model(pose_config), pose, synthetic_pose_crops(2, pose_config.input_size_wh), "bench")
    return detector, pose


def _make_photo(folder: Path, megapixels: int) -> Path:
    import cv2
    import numpy as np

    from amateur_drawings.synth import SynthConfig, generate_sample

    sample = generate_sample(0, 11, SynthConfig.model_validate({"photo": {"image_long_side_px": 1024}}))
    width, height = SIZES_WH[megapixels]
    drawing = sample.image if sample.image.shape[1] >= sample.image.shape[0] else np.rot90(sample.image).copy()
    photo = cv2.resize(drawing, (width, height), interpolation=cv2.INTER_LINEAR)
    path = folder / f"photo_{megapixels}mp.jpg"
    cv2.imwrite(str(path), cv2.cvtColor(photo, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 90])
    return path


def _rss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


def _run(photo: Path, detector: Path, pose: Path, long_side: int | None, limit_gb: float | None) -> dict:
    """One child run; killed when its resident memory passes ``limit_gb`` (checked every 20 ms)."""
    command = [sys.executable, __file__, "--child", str(photo), str(detector), str(pose), str(long_side or 0)]
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        child = subprocess.Popen(command, stdout=out, stderr=err, text=True)
        while child.poll() is None:
            if limit_gb is not None and _rss_mb(child.pid) > limit_gb * 1024:
                child.kill()
                child.wait()
                return {"failed": "over the limit", "over_limit": True}
            time.sleep(0.02)
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    if child.returncode != 0:
        last = (stderr.strip().splitlines() or ["(no message)"])[-1]
        return {"failed": last[:160]}
    return json.loads(stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="12,48,99", help="megapixels of the photos (of 12, 48, 99)")
    parser.add_argument("--baseline-sizes", default="12,48,99", help="sizes the baseline runs at")
    parser.add_argument("--baseline-limit-gb", type=float, default=6.0)
    parser.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        photo, detector, pose, long_side = args.child
        _child(photo, detector, pose, int(long_side) or None)
        return
    sizes = [int(v) for v in args.sizes.split(",")]
    baseline_sizes = {int(v) for v in args.baseline_sizes.split(",") if v}
    print(f"threads: onnxruntime default ({os.cpu_count()} CPUs); OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}; "
          f"load average before {', '.join(f'{v:.2f}' for v in os.getloadavg())} (others share this machine)")
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        detector, pose = _make_models(folder)
        print(f"{'photo':>22} | {'baseline peak':>14} | {'ours peak':>10} | {'ratio':>6} | {'ours s':>6} | detections, "
              "crop (full resolution)")
        for megapixels in sizes:
            photo = _make_photo(folder, megapixels)
            width, height = SIZES_WH[megapixels]
            ours = _run(photo, detector, pose, 1000, None)
            baseline = _run(photo, detector, pose, None, args.baseline_limit_gb) if megapixels in baseline_sizes \
                else {"failed": "not run"}
            ours_text = f"{ours['peak_mb']:.0f} MB" if "peak_mb" in ours else "failed"
            if "peak_mb" in baseline:
                base_text = f"{baseline['peak_mb']:.0f} MB"
                ratio = f"{baseline['peak_mb'] / ours['peak_mb']:.1f}x" if "peak_mb" in ours else "-"
            elif baseline.get("over_limit"):
                base_text = f"over {args.baseline_limit_gb:g} GB"
                ratio = f">{args.baseline_limit_gb * 1024 / ours['peak_mb']:.1f}x" if "peak_mb" in ours else "-"
            else:
                base_text, ratio = ("not run" if baseline["failed"] == "not run" else "failed"), "-"
            print(f"{megapixels:>3} MP {width}x{height:<9} | {base_text:>14} | {ours_text:>10} | {ratio:>6} | "
                  f"{ours.get('seconds', float('nan')):6.1f} | {ours.get('detections', '-')}, "
                  f"{'x'.join(str(v) for v in ours.get('crop_wh', []))}"
                  + (f"  (ours failed: {ours['failed']})" if "failed" in ours else "")
                  + (f"  (baseline: {baseline['failed']})" if baseline.get("failed") not in (None, "not run",
                                                                                           "over the limit") else ""))
            photo.unlink()
    print(f"load average after {', '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
