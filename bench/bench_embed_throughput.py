"""Embedding extraction throughput on CPU (images/s through the trunk, eval mode) and the projected time and
feature memory for the paper's 1.7M uploads on one machine. The baseline is the paper's trunk (ResNet-50 at
224 px); ours are the lighter CPU settings. Decoding and cropping are not included (see bench_coco_loading.py).

    python bench/bench_embed_throughput.py [--trunks resnet50:224 resnet18:64 tiny:64] [--batch 32] [--threads 2]
        [--train tiny:64] [--train-batch 64]

``--train`` also times contrastive training steps (two views, trunk + head, NT-Xent, backward and SGD step; no
augmentation, which runs in a DataLoader worker) and projects one epoch over 1.7M crops.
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


def train_throughput(trunk_name: str, resolution: int, batch: int, seconds: float) -> float:
    """Training images/s (each image: two views forward and backward)."""
    from filtering.config import EmbedModelConfig
    from filtering.embed_model import ContrastiveModel

    model = ContrastiveModel(EmbedModelConfig(trunk=trunk_name, projection_hidden_dim=256, projection_dim=64))
    optimizer = torch.optim.SGD(model.parameters(), lr=0.01, momentum=0.9)
    views = torch.randn(batch, 3, resolution, resolution), torch.randn(batch, 3, resolution, resolution)

    def step() -> None:
        loss = model.loss(*views, temperature=0.1)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    step()  # warm-up
    done, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        step()
        done += batch
    return done / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trunks", nargs="+", default=["resnet50:224", "resnet18:64", "tiny:64"])
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--seconds", type=float, default=10.0, help="measuring time per trunk")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--train", nargs="*", default=[], help="trunk:resolution specs to time training steps of")
    parser.add_argument("--train-batch", type=int, default=64)
    parser.add_argument("--pool-grid", type=int, default=1,
                        help="extract.pool_grid: features are feature_dim * grid**2 wide (the pooling is negligible)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"threads {args.threads} (torch intra-op {torch.get_num_threads()}, OMP_NUM_THREADS="
          f"{os.environ.get('OMP_NUM_THREADS')}; {os.cpu_count()} CPUs); load average {load}; batch {args.batch}")
    rates = {}
    for spec in args.trunks:
        name, resolution = spec.split(":")
        rate = throughput(name, int(resolution), args.batch, args.seconds)
        rates[spec] = rate
        dim = TRUNK_DIMS[name] * args.pool_grid ** 2
        feature_gib = PAPER_N * dim * 4 / 2**30
        print(f"{spec:<14} {rate:8.1f} images/s; {PAPER_N:,} images: {PAPER_N / rate / 3600:7.1f} h, "
              f"features {feature_gib:.1f} GiB float32 ({dim}-d, pool_grid {args.pool_grid})")
    base = args.trunks[0]
    for spec in args.trunks[1:]:
        print(f"baseline {base}: {rates[base]:.1f} images/s; ours {spec}: {rates[spec]:.1f} images/s; "
              f"ratio {rates[spec] / rates[base]:.1f}x")
    for spec in args.train:
        name, resolution = spec.split(":")
        rate = train_throughput(name, int(resolution), args.train_batch, args.seconds)
        print(f"train {spec:<8} {rate:8.1f} images/s (batch {args.train_batch}, 2 views); one epoch over "
              f"{PAPER_N:,} crops: {PAPER_N / rate / 3600:7.1f} h")
    print(f"load average after: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
