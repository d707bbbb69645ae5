"""What reading a BVH clip at the joint-frame limit costs: the file's size and ``load_bvh``'s peak resident memory
over the interpreter's, the figures behind ``MAX_BVH_FILE_BYTES`` (``amateur_drawings/safety/limits.py``).

The clip is synthetic: 32 joints with six channels each and one End Site (33 joints) x 31,775 frames (1,048,575
joint-frames, just under ``MAX_BVH_JOINT_FRAMES``), each value written in 20 characters (``%19.13f``, seed 0).

    python bench/bench_bvh_memory.py [--clip /tmp/limit.bvh]
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

JOINTS, FRAMES = 32, 31_775
CHANNELS = "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"


def write_clip(path: Path) -> None:
    lines = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0", CHANNELS]
    for joint in range(1, JOINTS):
        lines += [f"JOINT j{joint}", "{", "OFFSET 0 1 0", CHANNELS]
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * JOINTS
    lines += ["MOTION", f"Frames: {FRAMES}", "Frame Time: 0.0333333"]
    rng = np.random.default_rng(0)
    with open(path, "w", encoding="ascii") as handle:
        handle.write("\n".join(lines) + "\n")
        for start in range(0, FRAMES, 1024):
            block = rng.uniform(-100, 100, (min(1024, FRAMES - start), JOINTS * 6))
            handle.write("\n".join(" ".join(f"{value:19.13f}" for value in row) for row in block) + "\n")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clip", default=None, help="where the clip is written (default: a temporary folder)")
    args = parser.parse_args()
    from amateur_drawings.animate.bvh import load_bvh
    from amateur_drawings.safety.limits import MAX_BVH_FILE_BYTES

    with tempfile.TemporaryDirectory() as scratch:
        path = Path(args.clip or Path(scratch) / "limit.bvh")
        if not path.exists():
            write_clip(path)
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        start = time.process_time()
        motion = load_bvh(path)
        cpu = time.process_time() - start
        peak_mib = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
        size = path.stat().st_size
    print(f"clip {motion.frames.shape[0]:,} frames x {motion.frames.shape[1]} channels, {len(motion.joint_names)} "
          f"joints: {size:,} bytes ({size / MAX_BVH_FILE_BYTES:.2f} of MAX_BVH_FILE_BYTES {MAX_BVH_FILE_BYTES:,})")
    print(f"load_bvh: peak resident memory {peak_mib:,.0f} MiB over the interpreter's ({peak_mib * 2 ** 20 / size:.1f}x "
          f"the file), {cpu:.1f} s of CPU")
    print(f"load average {', '.join(f'{v:.2f}' for v in os.getloadavg())} ({os.cpu_count()} CPUs, shared)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
