"""Embedding extraction throughput on CPU (images/s through the trunk, eval mode) and the projected time and
feature memory for the paper's 1.7M uploads on one machine. The baseline is the paper's trunk (ResNet-50 at
224 px); ours are the lighter CPU settings. Decoding and cropping are not included (see bench_coco_loading.py).

    python bench/bench_embed_throughput.py [--trunks resnet50:224 resnet18:64 tiny:64] [--batch 32] [--threads 2]
"""

from __future__ import annotations

import argparse
import os
import time

import torch

from filtering.embed_model import TRUNK_DIMS, build_trunk

PAPER_N = 1_700_000


def throughput(trunk_name: str, resolution: int, batch: int, seconds: float) -> float:
    trunk = build_trunk(trunk_name).eval()
    images = torch.randn(batch, 3, resolution, resolution)
    with torch.inference_mode():
        trunk(images)  # warm-up
        done, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            trunk(images)
            done += batch
    return done / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trunks", nargs="+", default=["resnet50:224", "resnet18:64", "tiny:64"])
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--seconds", type=float, default=10.0, help="measuring time per trunk")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"threads {args.threads} (of {os.cpu_count()} CPUs); load average {load}; batch {args.batch}")
    rates = {}
    for spec in args.trunks:
        name, resolution = spec.split(":")
        rate = throughput(name, int(resolution), args.batch, args.seconds)
        rates[spec] = rate
        feature_gib = PAPER_N * TRUNK_DIMS[name] * 4 / 2**30
        print(f"{spec:<14} {rate:8.1f} images/s; {PAPER_N:,} images: {PAPER_N / rate / 3600:7.1f} h, "
              f"features {feature_gib:.1f} GiB float32 ({TRUNK_DIMS[name]}-d)")
    base = args.trunks[0]
    for spec in args.trunks[1:]:
        print(f"baseline {base}: {rates[base]:.1f} images/s; ours {spec}: {rates[spec]:.1f} images/s; "
              f"ratio {rates[spec] / rates[base]:.1f}x")
    print(f"load average after: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
