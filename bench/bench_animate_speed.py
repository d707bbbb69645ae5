"""Benchmark: issue 14's speed goals, each timed against the code before them in the same run.

The baseline is the animation code at commit ``BASELINE_COMMIT`` (before issue 14's speed work), read with
``git show`` into temporary modules (its BVH parser and forward kinematics, its renderer, its Pillow GIF writer). The
whole job's baseline is ``JOB_BASELINE_COMMIT`` (main before issue 24's start-up work), extracted with ``git archive``
and run as its own process. Goals (issue 14):

* BVH parsing of zombie.bvh: at most 10 ms.
* Drawing a 512-px frame (rasterising, plus GIF or MP4 encoding): at most 2 ms.
* The whole char1 ``dab`` job to a GIF (``amateur-drawings animate --character char1 --motion dab --out x.gif``):
  under 2.5 s process wall time, median of several runs (issue 24: at most 1 s on 2 idle cores).

Every figure is given as wall-clock time and CPU time (this process; ffmpeg's own CPU apart), as the median of
several runs with the minimum beside it: other jobs share the machine, and when the load average exceeds the core
count the wall clock stretches while CPU time mostly does not. Baseline and ours run alternately, so a load that
drifts weighs on both alike. The load average before and after is printed.

Today's code is also timed without its C extension (``amateur_drawings/animate/_native.c``: the numpy renderer and
ffmpeg's GIF encoder it replaces, the fallback where no compiler is found), in the same run: render, GIF encoding,
drawing a frame, and the whole job with ``AMATEUR_DRAWINGS_NATIVE=0``.

Run: ``python bench/bench_animate_speed.py [--runs 5] [--job-runs 5] [--no-job | --job-only] [--stages]
[--baseline COMMIT] [--job-baseline COMMIT]`` (``--stages``: the job's stages in CPU seconds, today's code)
(needs the git history; ``--baseline`` times another commit's parser, renderer and GIF writer the same way, modules
moved since it aliased by :data:`MOVED_MODULES`; ``--job-baseline`` the commit whose whole job is the baseline,
default :data:`JOB_BASELINE_COMMIT`, main before issue 24's start-up work).
"""

from __future__ import annotations

import argparse
import importlib
import io
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
import types
from pathlib import Path

import cv2
import numpy as np

from amateur_drawings.animate.animation import animate, builtin_motions, rig_character
from amateur_drawings.animate.bvh import parse_bvh
from amateur_drawings.animate.character import load_character
from amateur_drawings.animate import render as render_module
from amateur_drawings.animate.output import gif as gif_module
from amateur_drawings.animate.output.gif import _gif_parts, decode_gif, write_gif
from amateur_drawings.animate.output.gif_palette import gif_palette
from amateur_drawings.animate.output.mp4 import write_mp4
from amateur_drawings.animate.render import fit_canvas
from amateur_drawings.sample_data import sample_character
from bench_animate import child_cpu_s, load, timed_samples  # this folder: run as python bench/bench_animate_speed.py

REPO_ROOT = Path(__file__).resolve().parents[1]
#: The last commit before issue 14's speed work: its parser, renderer and GIF writer are the baseline.
BASELINE_COMMIT = "b921e2c"
#: The whole job's baseline: main before this session's start-up and stage work for issue 24 (its own tree, run as a
#: process, so no module of it has to resolve against today's folders).
JOB_BASELINE_COMMIT = "376f566"
#: Modules that moved since :data:`BASELINE_COMMIT`: a baseline module importing the old name gets today's module.
MOVED_MODULES = {"amateur_drawings.fileio": "amateur_drawings.util.fileio"}


def baseline_module(path: str) -> types.ModuleType:
    """The module at ``path`` as it was at :data:`BASELINE_COMMIT` (imports resolve to today's package)."""
    try:
        source = subprocess.run(["git", "show", f"{BASELINE_COMMIT}:{path}"], cwd=REPO_ROOT, check=True,
                                capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError) as error:
        raise SystemExit(f"cannot read the baseline {path} at {BASELINE_COMMIT} (needs the git history): {error}")
    name = "baseline_" + Path(path).stem
    module = types.ModuleType(name)
    module.__file__ = f"{BASELINE_COMMIT}:{path}"
    sys.modules[name] = module  # dataclasses look their module up
    # The old module names, aliased to today's modules while the baseline's imports run.
    aliased = [old for old in MOVED_MODULES if old not in sys.modules]
    for old in aliased:
        sys.modules[old] = importlib.import_module(MOVED_MODULES[old])
    try:
        exec(compile(source, module.__file__, "exec"), module.__dict__)
    finally:
        for old in aliased:
            del sys.modules[old]
    return module


def summary(walls: list[float], cpus: list[float], result=None, children: list[float] | None = None) -> dict:
    """Medians and minima of wall and CPU seconds (and of child-process CPU seconds, when measured)."""
    out = {"wall": statistics.median(walls), "wall_min": min(walls), "cpu": statistics.median(cpus),
           "cpu_min": min(cpus), "result": result}
    if children is not None:
        out["children"] = statistics.median(children)
    return out


def timed(function, runs: int) -> dict:
    """Wall and CPU seconds (this process) of ``runs`` calls: medians and minima, and the last result."""
    walls, cpus, result = timed_samples(function, runs)
    return summary(walls, cpus, result)


def timed_pair(baseline, ours, runs: int) -> tuple[dict, dict]:
    """Both functions ``runs`` times, alternating (baseline, ours, baseline, ...), so that a load that drifts
    during the measurement weighs on both alike; child-process CPU (ffmpeg) is measured per call too."""
    samples = {name: ([], [], [], None) for name in ("baseline", "ours")}
    for _ in range(runs):
        for name, function in (("baseline", baseline), ("ours", ours)):
            walls, cpus, children, _ = samples[name]
            before = child_cpu_s()
            wall, cpu = time.perf_counter(), time.process_time()
            result = function()
            cpus.append(time.process_time() - cpu)
            walls.append(time.perf_counter() - wall)
            children.append(child_cpu_s() - before)
            samples[name] = (walls, cpus, children, result)
    return tuple(summary(walls, cpus, result, children) for walls, cpus, children, result in samples.values())


def ms(seconds: float) -> str:
    return f"{seconds * 1e3:.2f} ms"


def compare(label: str, old: dict, new: dict, per: int = 1, goal_ms: float | None = None) -> None:
    """One line: baseline and ours per item (``per`` items in each timing), wall and CPU, and the ratios."""
    keys = ("wall", "wall_min", "cpu", "cpu_min")
    o, n = {k: old[k] / per for k in keys}, {k: new[k] / per for k in keys}
    verdict = {key: "met" if n[key] * 1e3 <= (goal_ms or 0) else "not met" for key in ("wall", "cpu")}
    goal = "" if goal_ms is None else f"; goal <= {goal_ms:g} ms: wall {verdict['wall']}, cpu {verdict['cpu']}"
    print(f"{label}: baseline wall {ms(o['wall'])} (min {ms(o['wall_min'])}), cpu {ms(o['cpu'])} | ours wall "
          f"{ms(n['wall'])} (min {ms(n['wall_min'])}), cpu {ms(n['cpu'])} | {o['wall'] / n['wall']:.1f}x wall, "
          f"{o['cpu'] / n['cpu']:.1f}x cpu{goal}")


def bench_bvh(runs: int) -> None:
    old_bvh = baseline_module("amateur_drawings/animate/bvh.py")
    path = builtin_motions()["zombie"]
    text = path.read_text(encoding="utf-8")
    old, new = timed_pair(lambda: old_bvh.parse_bvh(text, str(path)), lambda: parse_bvh(text, str(path)), runs)
    motion = new["result"]
    assert np.array_equal(motion.frames, old["result"].frames)
    compare(f"BVH parse zombie.bvh ({motion.num_frames} frames, {motion.frames.shape[1]} channels)", old, new,
            goal_ms=10.0)
    # Both parse anew each time (a parsed clip may cache its positions).
    old_fk, new_fk = timed_pair(lambda: old_bvh.parse_bvh(text, str(path)).world_positions(),
                                lambda: parse_bvh(text, str(path)).world_positions(), runs)
    difference = float(np.abs(old_fk["result"] - new_fk["result"]).max())
    compare(f"BVH parse + forward kinematics, zombie.bvh (positions agree to {difference:.1e})", old_fk, new_fk)


def machine_speed() -> str:
    """A fixed workload's time, to compare runs on a shared (virtual) machine whose speed drifts: the absolute
    figures of two runs compare only when this does (the ratios, baseline and ours alternating, hold anyway)."""
    values = np.random.default_rng(0).random(10_000_000).astype(np.float32)
    best = min(timed_samples(values.sum, 5)[0])
    return f"machine speed check: float32 sum {best / values.size * 1e9:.3f} ns an element (lower is faster)"


def fallback(function):
    """``function`` run with the C extension switched off (today's numpy renderer and ffmpeg GIF encoder)."""
    def call():
        saved = render_module.native, gif_module.native
        render_module.native = gif_module.native = None
        try:
            return function()
        finally:
            render_module.native, gif_module.native = saved
    return call


def bench_drawing(runs: int) -> None:
    old_render = baseline_module("amateur_drawings/animate/render.py")
    character = load_character(sample_character("char1"))
    rigged = rig_character(character)
    clip = animate(rigged, "dab", max_size_px=512)
    frames = len(clip.frames)
    height, width = clip.frames[0].shape[:2]
    # The same vertices and draw orders, as animate() computed them, rendered by each renderer.
    deformed = rigged.deform(clip.retargeted[0].joint_positions)
    canvas = fit_canvas([deformed], max_size_px=512)
    orders = clip.retargeted[0].draw_order
    baseline_renderer = old_render.MeshRenderer(rigged.mesh, character.texture, character.mask)
    old, new = timed_pair(lambda: [baseline_renderer.render(deformed[f], orders[f], canvas) for f in range(frames)],
                          lambda: [rigged.renderer.render(deformed[f], orders[f], canvas) for f in range(frames)], runs)
    old_frames, new_frames = old["result"], new["result"]
    mad = float(np.mean([np.abs(a.astype(np.int16) - b).mean() for a, b in zip(old_frames, new_frames)]))
    worst = int(max(np.abs(a.astype(np.int16) - b).max() for a, b in zip(old_frames, new_frames)))
    compare(f"render char1 dab, {frames} frames {width}x{height}, per frame (frames agree: mean abs difference "
            f"{mad:.4f} levels, max {worst})", old, new, per=frames)
    # Today's numpy fallback against the C renderer, both drawing into one reused buffer (as a streamed clip that
    # is not kept draws: animate_to(keep_frames=False), the CLI's way), and both into fresh frames.
    buffer = np.zeros((canvas.height, canvas.width, 4), np.uint8)

    def render_reused():
        for f in range(frames):
            buffer.fill(0)
            rigged.renderer.render(deformed[f], orders[f], canvas, out=buffer)

    render_fresh = lambda: [rigged.renderer.render(deformed[f], orders[f], canvas) for f in range(frames)]
    numpy_render, c_render = timed_pair(fallback(render_reused), render_reused, runs)
    visits = []
    for f in range(frames):
        rigged.renderer.render(deformed[f], orders[f], canvas)
        visits.append(rigged.renderer.covered_pixels)
    opaque = np.mean([(frame[..., 3] >= 128).sum() for frame in clip.frames])
    print(f"per frame: {len(rigged.mesh.triangles)} triangles, {np.mean(visits):.0f} pixels covered (with "
          f"overlaps), {opaque:.0f} opaque pixels")
    compare(f"render per frame into a reused buffer, numpy fallback vs C extension "
            f"({'built' if render_module.native else 'NOT BUILT'})", numpy_render, c_render, per=frames)
    numpy_fresh, c_fresh = timed_pair(fallback(render_fresh), render_fresh, runs)
    c_mad = float(np.mean([np.abs(a.astype(np.int16) - b).mean() for a, b in zip(numpy_fresh["result"],
                                                                                   c_fresh["result"])]))
    compare(f"render per frame into fresh frames, numpy fallback vs C extension (frames differ by {c_mad:.5f} "
            f"levels on average)", numpy_fresh, c_fresh, per=frames)

    palette = gif_palette(new_frames, 64)
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        old_gif, new_gif = timed_pair(lambda: old_render.write_gif(folder / "old.gif", new_frames, clip.fps),
                                      lambda: write_gif(folder / "new.gif", new_frames, clip.fps), runs)
        ffmpeg_gif = new_gif["children"] / frames
        palette_s = timed(lambda: gif_palette(new_frames, 64), runs)["cpu"]
        decoded_old, decoded_new = decode_gif(folder / "old.gif"), decode_gif(folder / "new.gif")
        gif_mad = float(np.mean([np.abs(a.astype(np.int16) - b).mean() for a, b in zip(decoded_old, decoded_new)]))
        source_mad = float(np.mean([np.abs(a.astype(np.int16) - b)[b[..., 3] >= 128].mean()
                                    for a, b in zip(decoded_new, new_frames)]))
        sizes = (folder / "old.gif").stat().st_size / 1e6, (folder / "new.gif").stat().st_size / 1e6
        compare(f"GIF encoding per frame (Pillow LZW in this process vs ffmpeg beside it: + {ms(ffmpeg_gif)} of "
                f"ffmpeg CPU per frame; palette {ms(palette_s)} per clip; decoded frames differ by {gif_mad:.3f} "
                f"levels on average, from the rendered RGBA by {source_mad:.2f} on the figure; "
                f"{sizes[0]:.1f} vs {sizes[1]:.1f} MB)", old_gif, new_gif, per=frames)
        # Ours alone: one ffmpeg process against two (the default where a second core is idle), alternating.
        one, parts = timed_pair(lambda: write_gif(folder / "one.gif", new_frames, clip.fps, parts=1),
                                lambda: write_gif(folder / "parts.gif", new_frames, clip.fps, parts=2), runs)
        equal = all(np.array_equal(a, b) for a, b in zip(decode_gif(folder / "one.gif"),
                                                          decode_gif(folder / "parts.gif")))
        print(f"ours, GIF in one ffmpeg process vs 2 (default now: {_gif_parts(frames)}), the clip: wall "
              f"{one['wall']:.3f} vs "
              f"{parts['wall']:.3f} s (min {one['wall_min']:.3f} vs {parts['wall_min']:.3f}), this process's cpu "
              f"{one['cpu']:.3f} vs {parts['cpu']:.3f} s, ffmpeg's {one['children']:.3f} vs {parts['children']:.3f} s; "
              f"decoded frames equal: {equal}")
        # Today's ffmpeg GIF path (the fallback) against the C LZW, one thread each (as a streamed clip encodes).
        ffmpeg_gif, c_gif = timed_pair(fallback(lambda: write_gif(folder / "ffmpeg.gif", new_frames, clip.fps,
                                                                  palette=palette, parts=1)),
                                       lambda: write_gif(folder / "c.gif", new_frames, clip.fps, palette=palette,
                                                         parts=1), runs)
        same = all(np.array_equal(a, b) for a, b in zip(decode_gif(folder / "ffmpeg.gif"),
                                                         decode_gif(folder / "c.gif")))
        ffmpeg_cpu = (ffmpeg_gif["cpu"] + ffmpeg_gif["children"]) / frames
        compare(f"GIF encoding per frame, ffmpeg (fallback; cpu incl. ffmpeg's {ms(ffmpeg_cpu)}) vs C LZW in this "
                f"process (decoded frames equal: {same}; {(folder / 'ffmpeg.gif').stat().st_size / 1e6:.1f} vs "
                f"{(folder / 'c.gif').stat().st_size / 1e6:.1f} MB)", ffmpeg_gif, c_gif, per=frames)
        old_mp4, new_mp4 = timed_pair(lambda: old_render.write_mp4(folder / "old.mp4", new_frames, clip.fps),
                                      lambda: write_mp4(folder / "new.mp4", new_frames, clip.fps), runs)
        old_ffmpeg, new_ffmpeg = old_mp4["children"] / frames, new_mp4["children"] / frames
        compare(f"MP4 encoding per frame (ffmpeg's libx264 CPU beside it: {ms(old_ffmpeg)} baseline, "
                f"{ms(new_ffmpeg)} ours)", old_mp4, new_mp4, per=frames)
    # The goal's figure: drawing a frame = rendering + GIF encoding, CPU of every process and thread involved.
    with_children = lambda r: {k: r[k] + (r["children"] if k.startswith("cpu") else 0.0)
                               for k in ("wall", "wall_min", "cpu", "cpu_min")}
    fallback_total = {k: numpy_render[k] + with_children(ffmpeg_gif)[k] for k in ("wall", "wall_min", "cpu", "cpu_min")}
    c_total = {k: c_render[k] + with_children(c_gif)[k] for k in ("wall", "wall_min", "cpu", "cpu_min")}
    compare("drawing a 512-px frame as the streamed job does: render into a reused buffer + GIF encoding, numpy + "
            "ffmpeg fallback vs C extension (cpu incl. ffmpeg's)", fallback_total, c_total, per=frames, goal_ms=2.0)
    for label, old_write, new_write in (("GIF", old_gif, new_gif), ("MP4", old_mp4, new_mp4)):
        total_old = {k: old[k] + old_write[k] for k in ("wall", "wall_min", "cpu", "cpu_min")}
        total_new = {k: new[k] + new_write[k] for k in ("wall", "wall_min", "cpu", "cpu_min")}
        # The encoder's own process counts too: CPU with ffmpeg's added (the baseline's GIF LZW ran in-process).
        with_ffmpeg = ((total_old["cpu"] + old_write["children"]) / frames,
                       (total_new["cpu"] + new_write["children"]) / frames)
        compare(f"drawing a 512-px frame, kept clip (fresh frames; write_gif's default threads): render + {label} "
                f"encoding (cpu incl. ffmpeg's: baseline "
                f"{ms(with_ffmpeg[0])}, ours {ms(with_ffmpeg[1])})", total_old, total_new, per=frames, goal_ms=2.0)


def installed_environment(pycache: Path, **settings: str) -> dict[str, str]:
    """This process's environment with ``settings``, byte code cached under ``pycache`` (see :func:`bench_job`)."""
    environment = dict(os.environ, PYTHONPYCACHEPREFIX=str(pycache), **settings)
    environment.pop("PYTHONDONTWRITEBYTECODE", None)
    return environment


def bench_job(runs: int, baseline: str = JOB_BASELINE_COMMIT) -> None:
    """The whole CLI job as separate processes: today's code against the ``baseline`` commit's (git archive).

    Both run as an installed package does: their modules' byte code cached (in a temporary folder,
    ``PYTHONPYCACHEPREFIX``, written by the first, untimed pair of runs), even where the environment says
    ``PYTHONDONTWRITEBYTECODE`` (this machine's does: every run then compiled some 60 modules anew, about 0.1 s of
    CPU that no installed copy spends)."""
    character = sample_character("char1")
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        archive = subprocess.run(["git", "archive", baseline, "amateur_drawings", "setup.py"], cwd=REPO_ROOT,
                                 check=True, capture_output=True).stdout
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(folder / "baseline", filter="data")
        # git archive has no build output: the baseline's C extensions are built from its own sources (as its
        # install would), so it is timed as its users ran it.
        built = subprocess.run([sys.executable, "setup.py", "build_ext", "--inplace"], cwd=folder / "baseline",
                               capture_output=True, text=True)
        extensions = sorted(p.name for p in (folder / "baseline" / "amateur_drawings" / "animate").glob("_*.so"))
        print(f"baseline {baseline}: its C extensions built: {', '.join(extensions) or 'none'}"
              + ("" if built.returncode == 0 else f" (build failed: {built.stderr.strip().splitlines()[-1:]})"))
        # The baseline package shadows the editable install: its folder first on sys.path, the install's finder off.
        launcher = ("import sys, runpy; sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in "
                    "repr(f).lower()]; sys.path.insert(0, sys.argv.pop(1)); "
                    "runpy.run_module('amateur_drawings.cli.main', run_name='__main__')")
        arguments = ["animate", "--character", str(character), "--motion", "dab"]
        commands = {
            "baseline": [sys.executable, "-c", launcher, str(folder / "baseline"), *arguments, "--out",
                         str(folder / "old.gif")],
            "ours": [sys.executable, "-m", "amateur_drawings.cli.main", *arguments, "--out", str(folder / "new.gif")],
            "ours without the C extension": [sys.executable, "-m", "amateur_drawings.cli.main", *arguments, "--out",
                                             str(folder / "fallback.gif")],
        }
        results: dict[str, list[tuple[float, float]]] = {name: [] for name in commands}
        environment = installed_environment(folder / "pycache", OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"))
        for run in range(runs + 1):  # alternate, so drifting load hits both; the first pair warms the caches
            for name, command in commands.items():
                children, start = child_cpu_s(), time.perf_counter()
                extra = {"AMATEUR_DRAWINGS_NATIVE": "0"} if "without" in name else {}
                subprocess.run(command, check=True, capture_output=True, env={**environment, **extra}, cwd=folder)
                if run:
                    results[name].append((time.perf_counter() - start, child_cpu_s() - children))
        summary = {name: (statistics.median(w for w, _ in rows), min(w for w, _ in rows),
                          statistics.median(c for _, c in rows)) for name, rows in results.items()}
        (old_wall, old_min, old_cpu), (new_wall, new_min, new_cpu) = summary["baseline"], summary["ours"]
        fallback_wall, fallback_min, fallback_cpu = summary["ours without the C extension"]
        print(f"char1 dab job, ours without the C extension (AMATEUR_DRAWINGS_NATIVE=0), median of {runs}: "
              f"{fallback_wall:.2f} s wall (min {fallback_min:.2f}), {fallback_cpu:.2f} s cpu incl. children")
        print(f"char1 dab job to a GIF, whole process, median of {runs}: baseline ({baseline}) {old_wall:.2f} s wall (min "
              f"{old_min:.2f}), {old_cpu:.2f} s cpu incl. children | ours {new_wall:.2f} s wall (min {new_min:.2f}), "
              f"{new_cpu:.2f} s cpu | {old_wall / new_wall:.2f}x wall, {old_cpu / new_cpu:.2f}x cpu; goals: < 2.5 s "
              f"wall (issue 14): {'met' if new_wall < 2.5 else 'not met'}, <= 1 s wall on 2 idle cores (issue 24): "
              f"{'met' if new_wall <= 1.0 else 'not met'} here at load {load()}")


STAGES_SCRIPT = r"""
import time
t0 = time.process_time()
import amateur_drawings.cli.animate, amateur_drawings.cli.main  # noqa: F401  (what the job imports)
from amateur_drawings.animate.animation import pose, rig_character
from amateur_drawings.animate.character import load_character
from amateur_drawings.animate.native import native
from amateur_drawings.animate.output.gif_palette import gif_palette, gif_palette_samples
from amateur_drawings.animate.render import fit_canvas
from amateur_drawings.sample_data import sample_character
import numpy as np
t1 = time.process_time()
rigged = rig_character(load_character(sample_character("char1")))
t2 = time.process_time()
result = pose(rigged, "dab", fps=25.0)[0]
vertices = rigged.deform(result.joint_positions)
t3 = time.process_time()
canvas = fit_canvas([vertices], max_size_px=512)
samples = [rigged.renderer.render(vertices[f], result.draw_order[f], canvas) for f in gif_palette_samples(len(vertices))]
palette = gif_palette(samples, samples=len(samples))
t4 = time.process_time()
out = np.zeros((canvas.height, canvas.width, 4), np.uint8)
render = encode = 0.0
for f in range(len(vertices)):
    a = time.process_time()
    out.fill(0)
    rigged.renderer.render(vertices[f], result.draw_order[f], canvas, out=out)
    b = time.process_time()
    native.gif_frame(out, canvas.width, canvas.height, palette.lookup, palette.near)
    render, encode = render + b - a, encode + time.process_time() - b
both = max(encode, (render + encode) / 2)
print(f"imports {t1 - t0:.3f}, character + rig {t2 - t1:.3f}, retarget + ARAP {t3 - t2:.3f}, palette frames + "
      f"palette {t4 - t3:.3f} ({len(palette.colours)} colours), render {render:.3f} and GIF encoding {encode:.3f} "
      f"({len(vertices)} frames); serial {t4 - t0:.3f} + on two cores max(encoding, (render + encoding) / 2) "
      f"{both:.3f} = {t4 - t0 + both:.3f}")
"""


def bench_job_stages(runs: int) -> None:
    """The job's stages, CPU seconds (today's code): a floor for its wall clock on two idle cores. The stages before
    the first frame is encoded are summed (their CPU includes the second thread ARAP and the palette's trial
    encodings use, so the sum is an upper bound of their wall time); the frames, drawn by two threads beside the one
    encoding thread, take at least the encoding and at least half of drawing and encoding together. Without process
    start, the interpreter's own start-up and the file write."""
    with tempfile.TemporaryDirectory() as folder:
        environment = installed_environment(Path(folder), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
        for run in range(runs + 1):  # the first writes the byte code
            stages = subprocess.run([sys.executable, "-c", STAGES_SCRIPT], check=True, capture_output=True,
                                    text=True, env=environment, cwd=REPO_ROOT).stdout.strip()
            if run:
                print(f"char1 dab job stages, CPU s (run {run} of {runs}, load {load()}): {stages}")


def main() -> None:
    global BASELINE_COMMIT
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="timed runs per in-process measurement (default 5)")
    parser.add_argument("--job-runs", type=int, default=5, help="timed runs of each whole job (default 5)")
    parser.add_argument("--no-job", action="store_true", help="skip the whole-job processes")
    parser.add_argument("--job-only", action="store_true", help="only the whole-job processes (e.g. with --baseline "
                        "main, to time a change's start-up)")
    parser.add_argument("--stages", action="store_true", help="also the job's stages, CPU seconds (today's code)")
    parser.add_argument("--job-baseline", default=JOB_BASELINE_COMMIT,
                        help=f"the commit whose whole job ours is timed against (default {JOB_BASELINE_COMMIT})")
    parser.add_argument("--baseline", default=BASELINE_COMMIT,
                        help=f"the commit to time against (default {BASELINE_COMMIT}, before issue 14's speed work)")
    args = parser.parse_args()
    BASELINE_COMMIT = args.baseline
    print(f"{os.cpu_count()} CPUs; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}, OpenCV threads "
          f"{cv2.getNumThreads()}; baseline {BASELINE_COMMIT}; load average before: {load()}; {machine_speed()}")
    if not args.job_only:
        bench_bvh(max(args.runs, 15))
        bench_drawing(args.runs)
    if not args.no_job:
        bench_job(args.job_runs, args.job_baseline)
    if args.stages:
        bench_job_stages(args.job_runs)
    print(f"load average after: {load()}")


if __name__ == "__main__":
    main()
