"""Fixtures of the training tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from toy_task import TOY_CONFIG


@pytest.fixture
def toy_config(tmp_path: Path) -> Path:
    path = tmp_path / "toy.yaml"
    path.write_text(TOY_CONFIG)
    return path
