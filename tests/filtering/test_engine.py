"""The per-image stages on a real Dask cluster of 2 worker processes started here: a worker killed mid-run has its
shard redone, and the stages' results are identical to the single-process run."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from amateur_drawings.config import load_config
from amateur_drawings.errors import ConfigError
from filtering import pipeline
from filtering.config import FilterRunConfig
from filtering.embed_train import untrained_embedding_model
from filtering.engine import run_shards
from filtering.extract import load_embeddings
from filtering.signals import ARRAYS, load_signals
from tiny_curation import write_tiny_filter_config


@pytest.fixture(scope="module")
def cluster():
    """A local Dask cluster of 2 worker processes (the engine's own LocalCluster), as `dask scheduler` plus two
    `dask worker` would be: the stages reach it by its address only."""
    import cloudpickle
    from distributed import LocalCluster

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers need not import this test module
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as local:
        yield local


def _slow_shard(marker_dir: str, shard: int, seconds: float) -> int:
    Path(marker_dir, f"{shard}-{os.getpid()}").touch()  # which process started which shard
    time.sleep(seconds)
    return shard * 10


def test_a_worker_killed_mid_run_has_its_shard_redone(cluster, tmp_path):
    killed = []

    def kill_the_first_worker_that_starts() -> None:
        deadline = time.monotonic() + 120
        while not list(tmp_path.iterdir()) and time.monotonic() < deadline:
            time.sleep(0.02)
        shard, pid = (int(part) for part in sorted(tmp_path.iterdir())[0].name.split("-"))
        os.kill(pid, signal.SIGKILL)  # mid-task: the shard sleeps for seconds after its marker
        killed.append((shard, pid))

    done: dict[int, list[int]] = {}
    killer = threading.Thread(target=kill_the_first_worker_that_starts)
    killer.start()
    run_shards(cluster.scheduler_address, _slow_shard, [(k, (str(tmp_path), k, 2.0)) for k in range(4)],
               lambda shard, result: done.setdefault(shard, []).append(result))
    killer.join()
    assert done == {k: [k * 10] for k in range(4)}  # every shard's result arrived once
    shard, pid = killed[0]
    starts = [int(p.name.split("-")[1]) for p in tmp_path.glob(f"{shard}-*")]
    assert pid in starts and len(starts) >= 2 and set(starts) != {pid}  # redone by another worker process


def _config(tmp_path: Path, stream: Path, model: Path, name: str, *overrides: str) -> FilterRunConfig:
    (tmp_path / name).mkdir()
    path = write_tiny_filter_config(tmp_path / name, stream)
    return load_config(path, FilterRunConfig, [f"checkpoint={model}", "extract.shard_size=6", *overrides]).model


def test_stages_on_the_cluster_match_the_single_process_run(cluster, tiny_stream, tmp_path):
    model = untrained_embedding_model("tiny", 32, tmp_path / "model.pt")
    here = _config(tmp_path, tiny_stream, model, "here")
    there = _config(tmp_path, tiny_stream, model, "there", f"engine.address={cluster.scheduler_address}")
    for config in (here, there):
        pipeline.stage_embed(config, progress=False)
        pipeline.stage_signals(config, progress=False)
    paths = [pipeline.Paths(c.work_dir) for c in (here, there)]
    (ours, manifest), (theirs, their_manifest) = (load_embeddings(p.features) for p in paths)
    assert manifest["num_shards"] == 4 and manifest["entries"] == their_manifest["entries"]
    assert manifest["failures"] == their_manifest["failures"] and len(manifest["failures"]) == 2
    assert np.array_equal(ours, theirs)
    assert np.array_equal(load_embeddings(paths[0].features_whole)[0], load_embeddings(paths[1].features_whole)[0])
    (record, signals), (their_record, their_signals) = (load_signals(p.signals) for p in paths)
    assert record["sha256"] == their_record["sha256"] and record["failures"] == their_record["failures"]
    assert record["chunk_files"] == 6  # four chunks, four tasks
    for key in ARRAYS:
        assert np.array_equal(signals[key], their_signals[key], equal_nan=True), key


def test_a_bad_engine_address_is_one_line_naming_the_field():
    with pytest.raises(ConfigError, match="engine.address 'local:x'"):
        run_shards("local:x", int, [(0, ("1",))], lambda shard, result: None)
