"""Training step time: our trainer (``training.trainer.train``) vs a bare torchvision-references-style loop.

Both train the same tiny pose model (part A's SimpleBaseline, ResNet-18 trunk, 64x96 crops) on the same in-memory
samples (random crops with a random-flip augmentation) with the same batch, optimizer and schedule. The steady-state
step time is the median time between finished iterations, so model building, the one checkpoint at the epoch end and
the final evaluation are left out. Also reported: how fast the DataLoader alone delivers samples, against how fast
training consumes them (data loading is not the bottleneck when the first is much larger).

Then, at the CPU sweep configs (``configs/train/maskrcnn_r18w16_sweep_cpu.yaml``, ``pose_r18w32_sweep_cpu.yaml``)
on real synthetic photos (written to a temporary folder, 128 px, unless ``--data DIR`` names one): the training
dataset's DataLoader throughput (decode, augment, collate, with the config's ``num_workers``) against the samples per
second a training step consumes. ``--skip-real`` leaves that part out.

    python bench/bench_trainer.py [--iterations 30] [--batch-size 4] [--rounds 2] [--torch-threads 2] [--data DIR]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset, default_collate

from amateur_drawings.config import load_config


class CropSamples(Dataset):
    def __init__(self, num: int, size_wh=(64, 96), stride: int = 4, seed: int = 0):
        generator = torch.Generator().manual_seed(seed)
        width, height = size_wh
        self.images = torch.randn(num, 3, height, width, generator=generator)
        self.heatmaps = torch.rand(num, 17, height // stride, width // stride, generator=generator)

    def __len__(self) -> int:
        return len(self.images)

    def __getitem__(self, index: int) -> dict:
        image, heatmaps = self.images[index], self.heatmaps[index]
        if torch.rand(1).item() < 0.5:  # augmentation from torch's RNG, as the real datasets draw theirs
            image, heatmaps = image.flip(-1), heatmaps.flip(-1)
        return {"image": image, "heatmaps": heatmaps, "target_weight": torch.ones(17)}


class BenchTask:
    name = "pose"
    primary_metric = "neg_loss"

    def __init__(self, config, dataset: Dataset):
        from training.models import build_pose_model, pose_loss

        self.model_config, self.dataset = config.task.model, dataset
        self._build, self._loss = build_pose_model, pose_loss

    def build_model(self) -> nn.Module:
        return self._build(self.model_config)

    def train_dataset(self) -> Dataset:
        return self.dataset

    def collate(self, samples):
        return default_collate(samples)

    def loss(self, model, batch, device):
        heatmaps = model(batch["image"].to(device))
        return {"loss_heatmap": self._loss(heatmaps, batch["heatmaps"].to(device), batch["target_weight"].to(device))}

    def evaluate(self, model, device):
        return {"neg_loss": 0.0}

    def export(self, path, model, config_sha256):
        pass


CONFIG = """\
task: {name: pose, model: {backbone: resnet18, input_size_wh: [64, 96], deconv_channels: 64}}
data: {annotations: unused, images_dir: unused, train_split: unused, val_split: unused, batch_size: %(batch)d}
optimizer: {name: adam, lr: 0.0005, lr_reference_batch: %(batch)d, weight_decay: 0.0}
schedule: {epochs: 1, warmup_iterations: 10, step_epochs: []}
evaluation: {interval_epochs: 0}
early_stopping: {enabled: false}
checkpoint: {interval_iterations: 100000}
log_interval: 10
seed: 0
"""


def bare_loop(task: BenchTask, config, iterations: int) -> list[float]:
    """torchvision references' train_one_epoch, reduced to what both loops do: load, forward, backward, step."""
    torch.manual_seed(config.seed)
    model = task.build_model()
    model.train()
    optimizer = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=config.optimizer.lr)
    warmup = config.schedule.warmup_iterations
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda i: min(1.0, 0.001 + i / warmup))
    loader = DataLoader(task.dataset, batch_size=config.data.batch_size, shuffle=True, collate_fn=task.collate)
    stamps = [time.perf_counter()]
    for number, batch in enumerate(loader, 1):
        losses = task.loss(model, batch, torch.device("cpu"))
        loss = sum(losses.values())
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        scheduler.step()
        stamps.append(time.perf_counter())
        if number >= iterations:
            break
    return stamps


def our_loop(task: BenchTask, config, resolved, iterations: int) -> list[float]:
    from training.trainer import train

    stamps: list[float] = []
    with tempfile.TemporaryDirectory() as work_dir:
        train(task, config, Path(work_dir) / "run", resolved=resolved, progress=True,
              on_iteration=lambda i: stamps.append(time.perf_counter()))
    return stamps


def step_time(stamps: list[float]) -> float:
    steps = [b - a for a, b in zip(stamps, stamps[1:])][2:]  # the first steps warm up allocators and caches
    return statistics.median(steps[:-1])  # the last one includes the final evaluation and checkpoint


def loader_rate(dataset: Dataset, batch_size: int, collate) -> float:
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=True, collate_fn=collate)
    started = time.perf_counter()
    count = sum(len(batch["image"]) for batch in loader)
    return count / (time.perf_counter() - started)


REPO = Path(__file__).resolve().parents[1]
SWEEP_CONFIGS = (REPO / "configs/train/maskrcnn_r18w16_sweep_cpu.yaml", REPO / "configs/train/pose_r18w32_sweep_cpu.yaml")


def real_data_rates(data_dir: Path | None, steps: int = 8) -> None:
    """DataLoader samples/s vs training samples/s at the CPU sweep configs, on synthetic photos."""
    from amateur_drawings.coco import load_coco
    from amateur_drawings.dataset_tools.splits import SplitConfig, make_splits, write_splits
    from training.config import TrainConfig
    from training.tasks import build_task

    with tempfile.TemporaryDirectory() as scratch:
        if data_dir is None:
            from amateur_drawings.synth import SynthConfig, write_dataset

            data_dir = Path(scratch) / "data"
            write_dataset(data_dir, 48, seed=0, workers=1, progress=False, noisy=False,
                          config=SynthConfig.model_validate({"photo": {"image_long_side_px": 128}}))
        annotations = data_dir / "annotations.json"
        dataset = load_coco(annotations)
        splits = Path(scratch) / "splits"
        write_splits(make_splits(dataset.image_ids, SplitConfig(val_size=8, pool_size=len(dataset) - 8,
                                                                train_sizes=(len(dataset) - 8,))),
                     splits, source=str(annotations))
        for path in SWEEP_CONFIGS:
            overrides = [f"data.annotations={annotations}", f"data.images_dir={data_dir / 'images'}",
                         f"data.splits_dir={splits}", f"data.train_size={len(dataset) - 8}"]
            config = load_config(path, TrainConfig, overrides).model
            task = build_task(config)
            train_set = task.train_dataset()
            batch = config.data.batch_size
            loader = DataLoader(train_set, batch_size=batch, shuffle=True, collate_fn=task.collate,
                                num_workers=config.data.num_workers)
            started = time.perf_counter()
            count = 0
            for images in loader:
                count += len(images[0]) if isinstance(images, (tuple, list)) else len(images["image"])
            load_rate = count / (time.perf_counter() - started)
            torch.manual_seed(0)
            model = task.build_model()
            model.train()
            optimizer = torch.optim.SGD(model.parameters(), lr=1e-3, momentum=0.9)
            batches = [task.collate([train_set[(i * batch + j) % len(train_set)] for j in range(batch)])
                       for i in range(steps)]
            times = []
            for samples in batches:
                started = time.perf_counter()
                loss = sum(task.loss(model, samples, torch.device("cpu")).values())
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                times.append(time.perf_counter() - started)
            step_s = statistics.median(times[2:])
            print(f"{path.name}: {task.name}, batch {batch}, num_workers {config.data.num_workers}: data loading "
                  f"{load_rate:.0f} samples/s; training step {step_s * 1000:.0f} ms = {batch / step_s:.1f} samples/s; "
                  f"loading is {load_rate / (batch / step_s):.1f}x what training consumes")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--torch-threads", type=int, default=None)
    parser.add_argument("--data", type=Path, default=None, help="synthetic data dir (annotations.json, images/)")
    parser.add_argument("--skip-real", action="store_true", help="leave out the CPU sweep configs' real-data part")
    args = parser.parse_args()
    if args.torch_threads:
        torch.set_num_threads(args.torch_threads)

    from training.config import TrainConfig

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "bench.yaml"
        path.write_text(CONFIG % {"batch": args.batch_size})
        resolved = load_config(path, TrainConfig)
    config = resolved.model
    dataset = CropSamples(args.iterations * args.batch_size)
    task = BenchTask(config, dataset)

    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, OMP_NUM_THREADS "
          f"{os.environ.get('OMP_NUM_THREADS')}, OMP_WAIT_POLICY {os.environ.get('OMP_WAIT_POLICY')}, "
          f"load average {os.getloadavg()[0]:.2f} (cpus {os.cpu_count()})")
    print(f"pose model resnet18 64x96, batch {args.batch_size}, {args.iterations} iterations, best of {args.rounds}")
    bare, ours = [], []
    for _ in range(args.rounds):  # alternate, so that machine load changes hit both alike
        bare.append(step_time(bare_loop(task, config, args.iterations)))
        ours.append(step_time(our_loop(task, config, resolved, args.iterations)))
    bare_s, ours_s = min(bare), min(ours)
    print(f"bare loop : {bare_s * 1000:8.1f} ms/step  ({args.batch_size / bare_s:7.1f} samples/s)")
    print(f"trainer   : {ours_s * 1000:8.1f} ms/step  ({args.batch_size / ours_s:7.1f} samples/s)")
    print(f"overhead ratio trainer / bare: {ours_s / bare_s:.3f} (goal <= 1.05)")
    rate = loader_rate(dataset, args.batch_size, task.collate)
    print(f"data loading alone: {rate:.0f} samples/s, {rate / (args.batch_size / ours_s):.1f}x what training consumes")
    if not args.skip_real:
        print(f"CPU sweep configs on synthetic photos (threads {torch.get_num_threads()}):")
        real_data_rates(args.data)
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
