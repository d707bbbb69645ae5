"""Out-of-core features survive kill -9: a killed embedding or signals stage resumes at the first shard it had not
finished, keeps the shards it had, and ends with the arrays of an uninterrupted run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from amateur_drawings.config import load_config
from filtering import pipeline
from filtering.config import FilterRunConfig
from filtering.embed_train import untrained_embedding_model
from filtering.extract import load_embeddings
from filtering.signals import ARRAYS, load_signals
from tiny_curation import write_tiny_filter_config

STAGE = "import sys; from amateur_drawings.config import load_config; from filtering import pipeline; " \
        "from filtering.config import FilterRunConfig; " \
        "config = load_config(sys.argv[1], FilterRunConfig, sys.argv[3:]).model; " \
        "getattr(pipeline, sys.argv[2])(config, progress=False)"


def _kill_when(command: list[str], marker_dir: Path, pattern: str) -> dict[str, int]:
    """Run ``command``, SIGKILL it as soon as a file matching ``pattern`` appears under ``marker_dir``; the
    finished marker files then and their modification times."""
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    deadline = time.monotonic() + 300
    while not list(marker_dir.glob(pattern)) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.001)
    running = process.poll() is None
    process.send_signal(signal.SIGKILL)
    process.wait()
    finished = {path.name: path.stat().st_mtime_ns for path in marker_dir.glob(pattern)}
    if not running or not finished:  # the set-up, not the behaviour under test: the kill must land mid-stage
        pytest.fail(f"{marker_dir}: the kill did not land part way (still running: {running}, "
                    f"finished files: {len(finished)})")
    return finished


def test_embed_and_signals_resume_after_kill_9(tiny_stream, tmp_path):
    model = untrained_embedding_model("tiny", 32, tmp_path / "model.pt")
    folders = {name: tmp_path / name for name in ("killed", "whole_run")}
    configs = {}
    for name, folder in folders.items():
        folder.mkdir()
        path = write_tiny_filter_config(folder, tiny_stream)
        overrides = [f"checkpoint={model}", "extract.shard_size=1"]
        configs[name] = (path, overrides, load_config(path, FilterRunConfig, overrides).model)
    path, overrides, config = configs["killed"]
    paths = pipeline.Paths(config.work_dir)
    for stage, marker_dir, pattern in (("stage_embed", paths.features, "shard_*.json"),
                                       ("stage_signals", paths.signals / "parts", "*.json")):
        marker_dir.mkdir(parents=True, exist_ok=True)
        command = [sys.executable, "-c", STAGE, str(path), stage, *overrides]
        finished = _kill_when(command, marker_dir, pattern)
        total = 24 if stage == "stage_embed" else 22  # a shard per image (the 22 readable ones for signals)
        assert len(finished) < total, (stage, len(finished))  # some shards are left for the resume to make
        subprocess.run(command, check=True, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
        if stage == "stage_embed":  # the finished shards were kept, not redone
            assert {name: (marker_dir / name).stat().st_mtime_ns for name in finished} == finished
    _, _, whole_run = configs["whole_run"]
    pipeline.stage_embed(whole_run, progress=False)
    pipeline.stage_signals(whole_run, progress=False)
    reference = pipeline.Paths(whole_run.work_dir)
    (resumed, manifest), (expected, expected_manifest) = load_embeddings(paths.features), \
        load_embeddings(reference.features)
    assert manifest["entries"] == expected_manifest["entries"] and np.array_equal(resumed, expected)
    (record, signals), (expected_record, expected_signals) = load_signals(paths.signals), \
        load_signals(reference.signals)
    assert record["sha256"] == expected_record["sha256"] and record["failures"] == expected_record["failures"]
    for key in ARRAYS:
        assert np.array_equal(signals[key], expected_signals[key], equal_nan=True), key
    assert not [p for p in paths.features.iterdir() if p.name.startswith(".")]  # no partial file left as a shard
