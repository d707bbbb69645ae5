"""Benchmark: the animation path (issue 6).

* ARAP frames/s on char1: ours (matrices factorised once per character; a frame is back-substitutions) against the
  same two-step method solved from scratch every frame (``spsolve``, what a deformer re-solving its sparse systems
  per frame costs, as the reference project does), on the same retargeted zombie handle positions.
* Set-up per character (mesh + ARAP factorisation + renderer), for the three shared characters.
* BVH parse (+ forward kinematics) of zombie.bvh.
* Rendering a 5 s clip at 25 frames/s (retarget + ARAP + rasterise), and writing it as GIF and MP4.

* With ``--detector DET.onnx --pose POSE.onnx``: photo -> 5 s GIF end to end (models loaded, detection, crop,
  segmentation, pose, rig, animate, write), on char1's drawing pasted on a sheet of paper.

Run: ``python bench/bench_animate.py [--frames N] [--detector DET.onnx --pose POSE.onnx]``. Prints baseline, ours,
ratio, threads and machine load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from amateur_drawings.animate.animation import animate, builtin_motions, rig_character, write_clip
from amateur_drawings.animate.bvh import load_bvh
from amateur_drawings.animate.character import load_character
from amateur_drawings.animate.retarget import config_for_motion, prepare_motion, retarget

REPO_ROOT = Path(__file__).resolve().parents[1]


def shared_characters_dir() -> Path:
    for candidate in (REPO_ROOT.parent / "shared", REPO_ROOT / "shared"):
        if (candidate / "characters").is_dir():
            return candidate / "characters"
    raise SystemExit(f"shared characters not found next to or inside {REPO_ROOT}")


def timed(function, repeats: int = 3) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def threads() -> str:
    keys = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    settings = ", ".join(f"{k}={os.environ[k]}" for k in keys if k in os.environ) or "library defaults"
    return f"{os.cpu_count()} CPUs visible, {settings}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60, help="frames for the ARAP comparison (default 60)")
    parser.add_argument("--detector", help="exported detector ONNX, for the photo -> GIF timing")
    parser.add_argument("--pose", help="exported pose ONNX, for the photo -> GIF timing")
    args = parser.parse_args()
    characters = shared_characters_dir()
    print(f"threads: {threads()}; load average before: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")

    zombie_path = builtin_motions()["zombie"]
    parse_s, motion = timed(lambda: load_bvh(zombie_path))
    fk_s, _ = timed(lambda: motion.world_positions())
    print(f"BVH zombie.bvh ({motion.num_frames} frames, {len(motion.joint_names)} joints): parse {parse_s * 1e3:.1f} ms, "
          f"forward kinematics {fk_s * 1e3:.1f} ms")

    for folder in sorted(p for p in characters.iterdir() if p.is_dir()):
        character = load_character(folder)
        setups = [rig_character(character).setup_s for _ in range(3)]
        rigged = rig_character(character)
        print(f"set-up {folder.name}: {statistics.median(setups) * 1e3:.0f} ms "
              f"({rigged.mesh.num_vertices} vertices, {len(rigged.mesh.triangles)} triangles)")

    character = load_character(characters / "char1")
    rigged = rig_character(character)
    prepared = prepare_motion(motion, config_for_motion(motion))
    handles = retarget(prepared, character.skeleton).joint_positions[: args.frames]
    baseline_frames = handles[: max(5, args.frames // 6)]
    baseline_s, slow = timed(lambda: [rigged.deformer.deform_resolving(h) for h in baseline_frames], repeats=1)
    ours_loop_s, fast = timed(lambda: [rigged.deformer.deform(h) for h in handles])
    ours_batch_s, _ = timed(lambda: rigged.deformer.deform(handles))
    agree = max(float(np.abs(a - b).max()) for a, b in zip(slow, fast))
    baseline_fps = len(baseline_frames) / baseline_s
    loop_fps, batch_fps = len(handles) / ours_loop_s, len(handles) / ours_batch_s
    print(f"ARAP char1 ({rigged.mesh.num_vertices} vertices): baseline (re-solved per frame) {baseline_fps:.1f} frames/s; "
          f"ours {loop_fps:.0f} frames/s one at a time ({loop_fps / baseline_fps:.1f}x), "
          f"{batch_fps:.0f} frames/s as one batch ({batch_fps / baseline_fps:.1f}x); max difference {agree:.1e} px")

    def render_clip():
        return animate(rigged, motion, fps=25.0, max_frames=125)

    render_s, clip = timed(render_clip, repeats=1)
    with tempfile.TemporaryDirectory() as folder:
        gif_s, _ = timed(lambda: write_clip(clip, [Path(folder) / "clip.gif"]), repeats=1)
        mp4_s, _ = timed(lambda: write_clip(clip, [Path(folder) / "clip.mp4"]), repeats=1)
    size = clip.frames[0].shape
    print(f"5 s clip (125 frames at 25 frames/s, {size[1]}x{size[0]}): render {render_s:.2f} s "
          f"({125 / render_s:.0f} frames/s, {125 / render_s / 25:.1f}x real time); GIF write {gif_s:.2f} s, "
          f"MP4 write {mp4_s:.2f} s")
    if args.detector and args.pose:
        from amateur_drawings.animate.pipeline import OnnxDetector, OnnxPoseEstimator, character_from_photo

        photo = np.full((720, 640, 3), 255, np.uint8)
        photo[50:50 + character.height, 60:60 + character.width] = character.texture[..., :3]
        with tempfile.TemporaryDirectory() as folder:
            def photo_to_gif():
                stages = {}
                start = time.perf_counter()
                detector, pose = OnnxDetector(args.detector), OnnxPoseEstimator(args.pose)
                stages["load models"] = time.perf_counter() - start
                result = character_from_photo(photo, detector, pose)
                stages["photo -> character"] = time.perf_counter() - start - sum(stages.values())
                clip = animate(rig_character(result.character), motion, fps=25.0, max_frames=125)
                stages["rig + animate"] = time.perf_counter() - start - sum(stages.values())
                write_clip(clip, [Path(folder) / "photo.gif"])
                stages["write GIF"] = time.perf_counter() - start - sum(stages.values())
                return stages

            total_s, stages = timed(photo_to_gif, repeats=1)
        parts = ", ".join(f"{name} {seconds:.2f} s" for name, seconds in stages.items())
        print(f"photo -> 5 s GIF end to end: {total_s:.2f} s ({parts}); goal under 5 s on 2 cores")
    print(f"load average after: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
