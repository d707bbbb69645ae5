"""Fixtures of the curation tests: a tiny synthetic upload stream and tiny training configs."""

from __future__ import annotations

from pathlib import Path

import pytest

from amateur_drawings.synth import SynthConfig
from filtering.config import EmbedTrainConfig
from filtering.upload_stream import write_upload_stream


@pytest.fixture(scope="session")
def tiny_stream(tmp_path_factory) -> Path:
    """24 images at 64 px: drawings, re-photos, out-of-domain images and 2 truncated files."""
    out = tmp_path_factory.mktemp("stream")
    write_upload_stream(out, 24, seed=3, synth_config=SynthConfig.model_validate({"photo": {"image_long_side_px": 64}}),
                        num_unreadable=2, progress=False)
    return out


def tiny_train_config(**changes) -> EmbedTrainConfig:
    tree = {"model": {"trunk": "tiny", "projection_hidden_dim": 32, "projection_dim": 16},
            "augment": {"resolution_px": 32}, "steps": 4, "batch_size": 4, "cache_long_side_px": 40,
            "checkpoint_every_steps": 1, "threads": 1}
    tree.update(changes)
    return EmbedTrainConfig.model_validate(tree)
