"""Benchmark: the animation path (issue 6), each part against a baseline timed in the same run.

* BVH parse (+ forward kinematics) of zombie.bvh, against playing the clip (its length in seconds).
* Set-up per character (mesh + ARAP factorisation and precomputation + renderer), for the sample characters,
  split by stage.
* ARAP frames/s on char1: ours (matrices factorised once per character; a frame is a small dense product and two
  back-substitutions) against the same two-step method solved from scratch every frame (``spsolve``, what a
  deformer re-solving its sparse systems per frame costs, as the reference project does), on the same retargeted
  zombie handle positions; the two must agree.
* Rasterising a 5 s clip (125 frames at 25 frames/s) into triangle id buffers: the span rasteriser against one
  ``cv2.fillConvexPoly`` per triangle, same frames, coverage agreement printed; then the whole textured frames
  (``bench/bench_animate_speed.py`` times those, GIF/MP4 encoding and BVH parsing against the code before issue 14).
* The 5 s clip end to end: retarget + ARAP + render, GIF write, MP4 write (ffmpeg's own CPU reported apart), against
  real time (5 s).
* With ``--detector DET.onnx --pose POSE.onnx``: photo -> 5 s GIF end to end through ``animate_photo`` (models loaded,
  detection, crop, segmentation, pose, rig, animate, write), on char1's drawing pasted on a sheet of paper, against
  the demo's "under 10 s" on cloud servers (quoted, not measured here) and the issue's goal of 5 s on 2 cores.

Every line gives wall-clock seconds and this process's CPU seconds: other jobs share the machine, and when the load
average exceeds the core count the wall clock stretches while CPU time does not. Threads, ``OMP_WAIT_POLICY`` and
the load average before and after are printed.

Run: ``python bench/bench_animate.py [--frames N] [--detector DET.onnx --pose POSE.onnx]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from amateur_drawings.animate.animation import animate, builtin_motions, rig_character, write_clip
from amateur_drawings.animate.arap import ArapDeformer
from amateur_drawings.animate.bvh import load_bvh
from amateur_drawings.animate.character import load_character
from amateur_drawings.animate.mesh import build_mesh
from amateur_drawings.animate.render import (
    MeshRenderer, fit_canvas, rasterize_triangles, rasterize_triangles_reference,
)
from amateur_drawings.animate.retarget import prepare_motion, resample_indices, retarget
from amateur_drawings.animate.retarget_config import config_for_motion
from amateur_drawings.sample_data import CHARACTERS_DIR

CLIP_FRAMES, CLIP_FPS = 125, 25.0  # a 5 s clip


def timed_samples(function, repeats: int) -> tuple[list[float], list[float], object]:
    """Wall seconds and CPU seconds (this process, all threads) of each of ``repeats`` calls, and the last result."""
    walls, cpus, result = [], [], None
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        result = function()
        cpus.append(time.process_time() - cpu)
        walls.append(time.perf_counter() - wall)
    return walls, cpus, result


def timed(function, repeats: int = 3) -> tuple[float, float, object]:
    """Median wall seconds, median CPU seconds (this process, all threads) and the last result."""
    walls, cpus, result = timed_samples(function, repeats)
    return statistics.median(walls), statistics.median(cpus), result


def child_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def load() -> str:
    return ", ".join(f"{v:.2f}" for v in os.getloadavg())


def threads() -> str:
    keys = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_WAIT_POLICY")
    settings = ", ".join(f"{k}={os.environ.get(k, 'unset')}" for k in keys)
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (f"{os.cpu_count()} CPUs visible, {usable} usable; {settings}; OpenCV threads {cv2.getNumThreads()}; "
            "onnxruntime intra-op threads: its default (one per physical core)")


def ms(seconds: float) -> str:
    return f"{seconds * 1e3:.1f} ms"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60, help="frames for the ARAP comparison (default 60)")
    parser.add_argument("--detector", help="exported detector ONNX, for the photo -> GIF timing")
    parser.add_argument("--pose", help="exported pose ONNX, for the photo -> GIF timing")
    args = parser.parse_args()
    characters = CHARACTERS_DIR
    print(f"threads: {threads()}")
    print(f"load average before: {load()} (1, 5, 15 min)")

    # --- BVH ---------------------------------------------------------------------------------------------------
    zombie_path = builtin_motions()["zombie"]
    parse_s, parse_cpu, motion = timed(lambda: load_bvh(zombie_path), repeats=5)
    fk_s, _, _ = timed(lambda: dataclasses.replace(motion).world_positions(), repeats=5)  # a copy: not yet cached
    clip_s = motion.num_frames * motion.frame_time_s
    print(f"BVH zombie.bvh ({motion.num_frames} frames, {len(motion.joint_names)} joints, {clip_s:.1f} s of motion): "
          f"parse {ms(parse_s)} (cpu {ms(parse_cpu)}), forward kinematics {ms(fk_s)}; "
          f"{clip_s / (parse_s + fk_s):.0f}x faster than playing the clip")

    # --- Set-up per character ------------------------------------------------------------------------------------
    for folder in sorted(p for p in characters.iterdir() if p.is_dir()):
        character = load_character(folder)
        stages: dict[str, list[float]] = {"mesh": [], "ARAP": [], "renderer": []}
        for _ in range(3):
            start = time.perf_counter()
            mesh = build_mesh(character.mask, character.skeleton)
            stages["mesh"].append(time.perf_counter() - start)
            start = time.perf_counter()
            ArapDeformer(mesh.vertices, mesh.triangles, character.skeleton.positions)
            stages["ARAP"].append(time.perf_counter() - start)
            start = time.perf_counter()
            MeshRenderer(mesh, character.texture, character.mask)
            stages["renderer"].append(time.perf_counter() - start)
        total = sum(statistics.median(v) for v in stages.values())
        parts = ", ".join(f"{k} {ms(statistics.median(v))}" for k, v in stages.items())
        print(f"set-up {folder.name} ({mesh.num_vertices} vertices, {len(mesh.triangles)} triangles): {ms(total)} "
              f"({parts}); reference project 16-18 s (quoted in the issue, not measured here)")

    # --- ARAP ----------------------------------------------------------------------------------------------------
    character = load_character(characters / "char1")
    rigged = rig_character(character)
    prepared = prepare_motion(motion, config_for_motion(motion))
    whole_clip = retarget(prepared, character.skeleton).joint_positions
    handles = whole_clip[: args.frames]
    baseline_frames = handles[: max(5, args.frames // 6)]
    baseline_s, baseline_cpu, slow = timed(
        lambda: [rigged.deformer.deform_resolving(h) for h in baseline_frames], repeats=1)
    loop_s, loop_cpu, fast = timed(lambda: [rigged.deformer.deform(h) for h in handles])
    batch_s, batch_cpu, _ = timed(lambda: rigged.deformer.deform(handles))
    clip_batch_s, clip_batch_cpu, _ = timed(lambda: rigged.deformer.deform(whole_clip))  # what animate() does
    agree = max(float(np.abs(a - b).max()) for a, b in zip(slow, fast))
    baseline_fps = len(baseline_frames) / baseline_s
    loop_fps, batch_fps = len(handles) / loop_s, len(handles) / batch_s
    print(f"ARAP char1 ({rigged.mesh.num_vertices} vertices): baseline (re-solved per frame) {baseline_fps:.1f} "
          f"frames/s (cpu {baseline_cpu / len(baseline_frames) * 1e3:.1f} ms/frame); ours {loop_fps:.0f} frames/s "
          f"one at a time ({loop_fps / baseline_fps:.0f}x, cpu {loop_cpu / len(handles) * 1e3:.2f} ms/frame), "
          f"{batch_fps:.0f} frames/s as one batch ({batch_fps / baseline_fps:.0f}x, "
          f"cpu {batch_cpu / len(handles) * 1e3:.2f} ms/frame), {len(whole_clip) / clip_batch_s:.0f} frames/s for "
          f"the whole {len(whole_clip)}-frame clip as one batch ({len(whole_clip) / clip_batch_s / baseline_fps:.0f}x, "
          f"cpu {clip_batch_cpu / len(whole_clip) * 1e3:.2f} ms/frame); max difference {agree:.1e} px")

    # --- Rasteriser ----------------------------------------------------------------------------------------------
    indices = resample_indices(motion.num_frames, motion.frame_time_s, CLIP_FPS, CLIP_FRAMES)
    result = retarget(prepared, character.skeleton, "twisted", "auto", indices)
    vertices = rigged.deform(result.joint_positions)
    canvas = fit_canvas([vertices], max_size_px=512)
    corners_of = rigged.mesh.triangles
    screens = [((vertices[f] - canvas.origin) * canvas.scale)[corners_of] for f in range(len(indices))]

    def id_buffers(rasterizer):
        return [rasterizer(screen, canvas.width, canvas.height) for screen in screens]

    old_s, old_cpu, old_ids = timed(lambda: id_buffers(rasterize_triangles_reference), repeats=1)
    new_s, new_cpu, new_ids = timed(lambda: id_buffers(rasterize_triangles), repeats=3)
    agree = np.mean([((a >= 0) == (b >= 0)).mean() for a, b in zip(old_ids, new_ids)])
    render_s, render_cpu, _ = timed(lambda: [rigged.renderer.render(vertices[f], result.draw_order[f], canvas)
                                             for f in range(len(indices))], repeats=3)
    print(f"triangle id buffers, {len(indices)} frames {canvas.width}x{canvas.height}: baseline (one "
          f"cv2.fillConvexPoly per triangle) {old_s:.2f} s (cpu {old_cpu:.2f} s); ours (span rasteriser) {new_s:.2f} s "
          f"(cpu {new_cpu:.2f} s); {old_s / new_s:.1f}x wall, {old_cpu / new_cpu:.1f}x cpu; coverage agrees on "
          f"{agree * 100:.2f}% of pixels. Whole textured frames: {render_s / len(indices) * 1e3:.2f} ms each (cpu "
          f"{render_cpu / len(indices) * 1e3:.2f} ms; bench/bench_animate_speed.py compares them with the renderer "
          "before issue 14)")

    # --- The 5 s clip end to end ---------------------------------------------------------------------------------
    real_s = CLIP_FRAMES / CLIP_FPS
    animate_s, animate_cpu, clip = timed(lambda: animate(rigged, motion, fps=CLIP_FPS, max_frames=CLIP_FRAMES))
    with tempfile.TemporaryDirectory() as folder:
        gif_s, gif_cpu, _ = timed(lambda: write_clip(clip, [Path(folder) / "clip.gif"]))
        children = child_cpu_s()
        mp4_s, mp4_cpu, _ = timed(lambda: write_clip(clip, [Path(folder) / "clip.mp4"]))
        ffmpeg_cpu = (child_cpu_s() - children) / 3
    total_s, total_cpu = animate_s + gif_s, animate_cpu + gif_cpu
    print(f"5 s clip ({CLIP_FRAMES} frames at {CLIP_FPS:.0f} frames/s, {clip.frames[0].shape[1]}x"
          f"{clip.frames[0].shape[0]}): retarget + ARAP + render {animate_s:.2f} s (cpu {animate_cpu:.2f} s); "
          f"GIF write {gif_s:.2f} s (cpu {gif_cpu:.2f} s); MP4 write {mp4_s:.2f} s (cpu {mp4_cpu:.2f} s here + "
          f"{ffmpeg_cpu:.2f} s in ffmpeg)")
    print(f"5 s clip to GIF: {total_s:.2f} s = {real_s / total_s:.1f}x faster than real time (cpu {total_cpu:.2f} s "
          f"= {real_s / total_cpu:.1f}x); to GIF + MP4: {total_s + mp4_s:.2f} s = "
          f"{real_s / (total_s + mp4_s):.1f}x; load average now {load()}")

    # --- Photo -> GIF --------------------------------------------------------------------------------------------
    if args.detector and args.pose:
        from amateur_drawings.animate.api import animate_photo

        photo = np.full((720, 640, 3), 255, np.uint8)
        photo[50:50 + character.height, 60:60 + character.width] = character.texture[..., :3]
        with tempfile.TemporaryDirectory() as folder:
            runs = []
            for _ in range(2):  # the first run also warms the file cache for the models
                cpu = time.process_time()
                outcome = animate_photo(photo, args.detector, args.pose, motion, [Path(folder) / "photo.gif"],
                                        max_frames=CLIP_FRAMES)
                runs.append((outcome.total_s, time.process_time() - cpu, outcome))
        wall_s, cpu_s, outcome = min(runs, key=lambda run: run[0])
        parts = ", ".join(f"{name} {seconds:.2f} s" for name, seconds in outcome.timings_s.items())
        print(f"photo -> 5 s GIF end to end: {wall_s:.2f} s (cpu {cpu_s:.2f} s; best of 2) ({parts}); goal under "
              f"5 s on 2 cores; the demo's 'under 10 s' on cloud servers: {10.0 / wall_s:.1f}x")
    else:
        print("photo -> GIF: skipped (give --detector DET.onnx --pose POSE.onnx, e.g. from `amateur-drawings export`)")
    print(f"load average after: {load()}")


if __name__ == "__main__":
    main()
