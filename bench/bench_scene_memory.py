"""Benchmark: the peak memory of ``animate --scene`` against ``animate --character`` on the same clip (issue 24).

Three processes per run, each measured by ``/usr/bin/time -v`` (maximum resident set size, and user + system CPU):

* **scene, streamed** (ours): ``amateur-drawings animate --scene examples/config/mvc/export_gif_example.yaml`` (the
  reference's scene: char3, its ``dab`` motion config, ``fair1_ppf``; a 500 x 500 window), each frame handed to
  the GIF writer as it is drawn and not kept;
* **scene, kept** (the baseline: how ``--scene`` wrote files before it streamed): the same scene's every frame
  drawn by ``render_scene`` and kept, then ``write_gif`` of the finished clip;
* **character**: ``amateur-drawings animate --character char3 --motion examples/config/motion/dab.yaml --retarget
  examples/config/retarget/fair1_ppf.yaml`` (the same clip on the same drawing, at most 512 px).

Goal: the streamed scene's peak within 1.2x the character's. The median of ``--runs`` runs of each is printed,
with the ratios and the load average before and after (other jobs share the machine; memory figures do not stretch
with load as times do). Data: the shipped real drawing char3 and the fair1 ``dab`` capture.

Run: ``python bench/bench_scene_memory.py [--runs 3]``
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
SCENE = "examples/config/mvc/export_gif_example.yaml"
GOAL_RATIO = 1.2

KEPT = """
import sys
from amateur_drawings.animate.output.gif import write_gif
from amateur_drawings.animate.scene import load_scene, render_scene
clip = render_scene(load_scene(sys.argv[1]), for_gif=True)
write_gif(sys.argv[2], clip.frames, clip.fps)
"""


def commands(folder: Path) -> dict[str, list[str]]:
    cli = [sys.executable, "-m", "amateur_drawings.cli.main", "-q", "animate"]
    return {
        "scene, streamed (ours)": cli + ["--scene", SCENE, "--out", str(folder / "scene.gif")],
        "scene, kept (before)": [sys.executable, "-c", KEPT, SCENE, str(folder / "kept.gif")],
        "character": cli + ["--character", "char3", "--motion", "examples/config/motion/dab.yaml", "--retarget",
                            "examples/config/retarget/fair1_ppf.yaml", "--out", str(folder / "character.gif")],
    }


def measured(command: list[str], cwd: Path) -> tuple[float, float]:
    """(peak resident memory in MiB, user + system CPU seconds) of one run."""
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    done = subprocess.run(["/usr/bin/time", "-v", *command], cwd=cwd, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{done.stderr[-2000:]}")

    def field(name: str) -> float:
        return float(re.search(rf"{re.escape(name)}: ([\d.]+)", done.stderr).group(1))

    return field("Maximum resident set size (kbytes)") / 1024.0, field("User time (seconds)") + field(
        "System time (seconds)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    print(f"load average before: {', '.join(f'{v:.2f}' for v in os.getloadavg())}; {os.cpu_count()} CPUs")
    with tempfile.TemporaryDirectory() as folder:
        jobs = commands(Path(folder))
        results: dict[str, list[tuple[float, float]]] = {name: [] for name in jobs}
        for _ in range(args.runs):  # alternately, so a drifting load weighs on each alike
            for name, command in jobs.items():
                results[name].append(measured(command, Path(folder)))
        sizes = {name: (Path(folder) / f).stat().st_size for name, f in
                 zip(jobs, ("scene.gif", "kept.gif", "character.gif"))}
    peak = {name: statistics.median(r[0] for r in runs) for name, runs in results.items()}
    for name, runs in results.items():
        cpu = statistics.median(r[1] for r in runs)
        print(f"{name:24s} peak {peak[name]:7.1f} MiB (runs: {', '.join(f'{r[0]:.0f}' for r in runs)}), "
              f"CPU {cpu:.2f} s, GIF {sizes[name] / 1e6:.2f} MB")
    ours, before, character = (peak[name] for name in jobs)
    print(f"scene streamed / character: {ours / character:.2f}x (goal <= {GOAL_RATIO}x: "
          f"{'met' if ours / character <= GOAL_RATIO else 'NOT met'}); scene kept / character: "
          f"{before / character:.2f}x; streamed / kept: {ours / before:.2f}x")
    print(f"load average after: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
