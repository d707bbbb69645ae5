"""Time `amateur-drawings models build` (issue 20, part 7: at most 15 minutes on 2 idle cores).

    python bench/bench_models_build.py [--config configs/models_build/default.yaml] [--baseline CONFIG] [--keep DIR]

Runs each recipe once into a fresh folder and prints its wall time, the machine's load average before and after,
the CPU seconds of every process of the build (read from /proc once a second: the build itself, which generates the
data and trains the detector, the spawned pose trainer and the data workers), and a projection for two idle cores:
the data workers' CPU over two, plus the larger of the two trainers' CPU (they run side by side, one core each),
plus the rest. On a loaded machine the wall time says little; the CPU seconds and the projection are what compare.
With --baseline, the baseline recipe runs first in the same invocation and the ratio of the projections is printed.
Linux only (/proc).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def _stat(pid: int) -> tuple[int, float, str] | None:
    """(parent pid, CPU seconds, command line) of ``pid``, or None when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        command = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return None
    return int(fields[1]), (int(fields[11]) + int(fields[12])) / CLOCK_TICKS, command


def _descendants(root: int) -> dict[int, tuple[float, str]]:
    parents, info = {}, {}
    for entry in Path("/proc").glob("[0-9]*"):
        stat = _stat(int(entry.name))
        if stat is not None:
            parents[int(entry.name)] = stat[0]
            info[int(entry.name)] = (stat[1], stat[2])
    out, frontier = {}, [root]
    while frontier:
        pid = frontier.pop()
        if pid in info:
            out[pid] = info[pid]
        frontier += [child for child, parent in parents.items() if parent == pid]
    return out


def _role(pid: int, root: int, command: str) -> str:
    if pid == root:
        return "build (data, detector, export, eval)"
    if "resource_tracker" in command:
        return "other"
    if "spawn_main" in command and "pipe_handle" in command:
        return "spawned (pose trainer or data worker)"
    return "other"


def run_build(config: str | None, out: Path, overrides: list[str]) -> dict:
    command = [sys.executable, "-m", "amateur_drawings.cli.main", "models", "build", str(out), "--no-progress"]
    if config:
        command += ["--config", config]
    if overrides:
        command += ["--set", *overrides]
    load_before = os.getloadavg()
    start = time.monotonic()
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    cpu: dict[int, tuple[float, str]] = {}
    while process.poll() is None:
        for pid, (seconds, line) in _descendants(process.pid).items():
            cpu[pid] = (max(seconds, cpu.get(pid, (0.0, ""))[0]), line)
        time.sleep(1.0)
    wall = time.monotonic() - start
    output = process.stdout.read() if process.stdout else ""
    if process.returncode != 0:
        raise SystemExit(f"models build failed ({process.returncode}):\n{output[-3000:]}")
    by_role: dict[str, list[float]] = {}
    for pid, (seconds, line) in cpu.items():
        by_role.setdefault(_role(pid, process.pid, line), []).append(seconds)
    main = sum(by_role.get("build (data, detector, export, eval)", [0.0]))
    spawned = sorted(by_role.get("spawned (pose trainer or data worker)", []), reverse=True)
    pose = spawned[0] if spawned else 0.0  # the pose trainer runs longest of the spawned processes
    workers = sum(spawned[1:])
    return {"wall_s": wall, "load_before": load_before, "load_after": os.getloadavg(), "cpu_main_s": main,
            "cpu_pose_s": pose, "cpu_data_workers_s": workers, "cpu_total_s": main + pose + workers,
            "projected_idle_2_cores_s": workers / 2 + max(main, pose), "output": output}


def _print(name: str, result: dict) -> None:
    load = lambda values: "/".join(f"{v:.1f}" for v in values)  # noqa: E731
    print(f"{name}: wall {result['wall_s']:.0f} s (load {load(result['load_before'])} before, "
          f"{load(result['load_after'])} after); CPU: build {result['cpu_main_s']:.0f} s, pose trainer "
          f"{result['cpu_pose_s']:.0f} s, data workers {result['cpu_data_workers_s']:.0f} s, total "
          f"{result['cpu_total_s']:.0f} s; projected on 2 idle cores {result['projected_idle_2_cores_s']:.0f} s "
          f"({result['projected_idle_2_cores_s'] / 60:.1f} min)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", help="build config (default: the shipped default)")
    parser.add_argument("--baseline", help="also time this config first, in the same run")
    parser.add_argument("--keep", help="build into this folder and keep it (default: a temporary folder)")
    parser.add_argument("--set", nargs="*", default=[], dest="overrides", help="overrides for both builds")
    args = parser.parse_args()
    print(f"threads: 1 per trainer (2 processes); cores: {os.cpu_count()}; load: {os.getloadavg()}")
    results = {}
    for name, config in (("baseline", args.baseline), ("ours", args.config)):
        if name == "baseline" and not config:
            continue
        with tempfile.TemporaryDirectory(prefix="bench_models_build_") as temp:
            out = Path(args.keep) / name if args.keep else Path(temp) / "models"
            results[name] = run_build(config, out, args.overrides)
            _print(f"{name} ({config or 'default'})", results[name])
    if "baseline" in results:
        ratio = results["baseline"]["projected_idle_2_cores_s"] / results["ours"]["projected_idle_2_cores_s"]
        print(f"ratio baseline / ours (projected idle time): {ratio:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
