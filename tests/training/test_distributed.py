"""The trainer under ``torch.distributed.run`` with 2 CPU processes (gloo): DDP, DistributedSampler, rank-0 files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import torch

from toy_task import TOY_SCRIPT, subprocess_env


def test_two_processes_train_and_rank_0_writes_one_checkpoint(toy_config: Path, tmp_path: Path):
    work_dir = tmp_path / "ddp"
    command = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
               str(TOY_SCRIPT), str(toy_config), str(work_dir)]
    completed = subprocess.run(command, env=subprocess_env(), capture_output=True, text=True, timeout=240)
    assert completed.returncode == 0, completed.stdout[-3000:] + completed.stderr[-3000:]

    assert sorted(p.name for p in work_dir.glob("*.pth")) == ["best.pth", "latest.pth"]
    assert not list(work_dir.glob(".*tmp*"))  # no temporary file left behind by a checkpoint write
    state = torch.load(work_dir / "latest.pth", map_location="cpu", weights_only=False)
    # 14 samples over 2 ranks: 7 each, 4 batches of 2, 2 iterations of 2 accumulated batches per epoch, 2 epochs.
    assert state["world_size"] == 2 and state["trainer"]["iteration"] == 4 and len(state["rng"]) == 2
    results = json.loads((work_dir / "results.json").read_text())
    assert results["effective_batch"] == 2 * 2 * 2 and results["status"] == "finished"
    lines = [json.loads(line) for line in (work_dir / "metrics.jsonl").read_text().splitlines()]
    assert [line["iteration"] for line in lines if line["kind"] == "train"] == [1, 2, 3, 4]  # rank 0 alone logs
    assert json.loads((work_dir / "environment.json").read_text())["world_size"] == 2
