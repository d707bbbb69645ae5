"""The synthetic upload stream's writer, ours against another checkout's code in one run: CPU a written upload, in a
fresh folder and in one that already holds as many entries as a 10,000-upload stream (an image and its box file
each), and that both wrote the same bytes.

Writing N files into one folder scanned the folder for killed writers' temporary files on every write (N² in all:
17 ms of CPU a write at 20,000 entries); the folder is now scanned once a minute by a big writer
(``amateur_drawings/util/fileio.py: BIG_FOLDER_ENTRIES``), and a drawing is rendered once for its original and all its
re-uploads.

    git archive 376f566 | (mkdir -p /tmp/base && tar -x -C /tmp/base)
    python bench/bench_upload_stream.py --baseline-root /tmp/base [--num 300] [--existing 20000]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_WRITE = """
import json, sys, time
from amateur_drawings.synth import SynthConfig
from amateur_drawings.synth.uploads import write_upload_stream
out, num = sys.argv[1], int(sys.argv[2])
config = SynthConfig.model_validate({"photo": {"image_long_side_px": 192}})
cpu = time.process_time()
write_upload_stream(out, num, 11, config, progress=False)
print(json.dumps({"cpu_s": time.process_time() - cpu}))
"""


def _write(root: Path, out: Path, num: int, existing: int) -> float:
    """CPU seconds of writing ``num`` uploads into ``out`` (``existing`` placeholder entries in its images folder
    first) by the code at ``root``."""
    images = out / "images"
    images.mkdir(parents=True)
    for number in range(existing):
        (images / f"placeholder_{number:06d}.txt").touch()
    done = subprocess.run([sys.executable, "-c", _WRITE, str(out), str(num)], capture_output=True, text=True,
                          cwd=root, env={**os.environ, "PYTHONPATH": str(root), "OMP_NUM_THREADS": "1"}, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])["cpu_s"]


def _digest(out: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(p for p in out.rglob("*") if p.is_file() and not p.name.startswith("placeholder_")):
        digest.update(path.relative_to(out).as_posix().encode() + path.read_bytes())
    return digest.hexdigest()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline-root", required=True, help="a checkout of the code to compare with")
    parser.add_argument("--num", type=int, default=300, help="uploads written by each")
    parser.add_argument("--existing", type=int, default=20000, help="entries already in the folder, the second time")
    args = parser.parse_args()
    base = Path(args.baseline_root).resolve()
    print(f"{args.num} uploads of seed 11 at 192 px; load average {os.getloadavg()[0]:.1f}", flush=True)
    with tempfile.TemporaryDirectory() as scratch:
        for existing in (0, args.existing):
            cpu, digests = {}, {}
            for name, root in (("baseline", base), ("ours", ROOT)):
                out = Path(scratch) / f"{name}_{existing}"
                cpu[name] = _write(root, out, args.num, existing)
                digests[name] = _digest(out)
                shutil.rmtree(out)
            print(f"folder with {existing:,} entries: baseline {cpu['baseline'] / args.num * 1e3:.1f} ms of CPU an "
                  f"upload, ours {cpu['ours'] / args.num * 1e3:.1f}: {cpu['baseline'] / cpu['ours']:.2f}x; the same "
                  f"bytes: {digests['baseline'] == digests['ours']}; load average {os.getloadavg()[0]:.1f}", flush=True)
            if digests["baseline"] != digests["ours"]:
                raise SystemExit("the two writers wrote different files")


if __name__ == "__main__":
    main()
