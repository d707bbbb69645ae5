"""Run under ``torch.distributed.run`` (2 CPU processes, gloo): a few steps of a paper config with the trainer's own
pieces (``build_task``, ``init_distributed``, ``DistributedDataParallel`` as ``training.trainer.prepare_run`` wraps
it, the task's loss and collate, the ``DistributedSampler``), checking at every step that the gradient DDP leaves
on each parameter is the mean over the ranks of the gradients each rank computes alone, and that the ranks' weights
stay equal after the optimizer step. Prints one JSON line per rank; exits non-zero on a failed check::

    python -m torch.distributed.run --standalone --nproc_per_node=2 bench/paper_ddp_check.py \
        CONFIG STEPS KEY=VALUE...
"""

from __future__ import annotations

import json
import sys
import time

import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import DataLoader, DistributedSampler

from amateur_drawings.config import load_config
from training.config import TrainConfig
from training.distributed import init_distributed
from training.tasks import build_task


def _gradients(model: nn.Module) -> list[torch.Tensor]:
    return [p.grad.detach().clone() if p.grad is not None else torch.zeros_like(p) for p in model.parameters()
            if p.requires_grad]


def main() -> int:
    config_path, steps, overrides = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    config = load_config(config_path, TrainConfig, overrides).model
    context = init_distributed("cpu")
    task = build_task(config)
    torch.manual_seed(config.seed)
    model = task.build_model()
    ddp = nn.parallel.DistributedDataParallel(model)  # as prepare_run wraps it on CPU (rank 0's weights broadcast)
    optimizer = torch.optim.SGD([p for p in model.parameters() if p.requires_grad], lr=1e-3)
    dataset = task.train_dataset()
    sampler = DistributedSampler(dataset, num_replicas=context.world_size, rank=context.rank, shuffle=False)
    loader = iter(DataLoader(dataset, batch_size=config.data.batch_size, sampler=sampler, collate_fn=task.collate))
    worst, start = 0.0, time.perf_counter()
    for step in range(steps):
        batch = next(loader)
        # The same sampling on both passes (the RPN and RoI heads draw their training samples at random).
        torch.manual_seed(1000 * step + context.rank)
        optimizer.zero_grad(set_to_none=True)
        with ddp.no_sync():
            sum(task.loss(ddp, batch, context.device).values()).backward()
        local = _gradients(model)
        torch.manual_seed(1000 * step + context.rank)
        optimizer.zero_grad(set_to_none=True)
        sum(task.loss(ddp, batch, context.device).values()).backward()
        averaged = _gradients(model)
        for mine, reduced in zip(local, averaged):
            everyone = [torch.empty_like(mine) for _ in range(context.world_size)]
            dist.all_gather(everyone, mine)
            mean = torch.stack(everyone).mean(0)
            scale = float(mean.abs().max()) + 1e-12
            worst = max(worst, float((reduced - mean).abs().max()) / scale)
        optimizer.step()
        flat = torch.cat([p.detach().reshape(-1) for p in model.parameters()])
        weights = [torch.empty_like(flat) for _ in range(context.world_size)]
        dist.all_gather(weights, flat)
        if not torch.equal(weights[0], weights[1]):
            print(json.dumps({"rank": context.rank, "error": f"step {step + 1}: the ranks' weights differ"}))
            return 1
    differ = [torch.empty(1) for _ in range(context.world_size)]
    dist.all_gather(differ, torch.tensor([float(any(not torch.equal(a, b) for a, b in zip(local, averaged)))]))
    result = {"rank": context.rank, "world_size": context.world_size, "steps": steps, "task": task.name,
              "worst_relative_difference": worst, "local_differs_from_averaged": bool(max(float(d) for d in differ)),
              "seconds": time.perf_counter() - start}
    print(json.dumps(result), flush=True)
    dist.barrier()
    dist.destroy_process_group()
    return 0 if worst < 1e-4 else 1


if __name__ == "__main__":
    sys.exit(main())
