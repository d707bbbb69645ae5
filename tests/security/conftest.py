"""Fixtures of the security tests: a planted malicious pickle, tiny synthetic datasets, a COCO file with its images,
and a CVAT import of a hand-written XML body."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import pytest


class _Payload:
    """Unpickling this runs ``exec(code)``: what a shared checkpoint could do to whoever loads it unsafely."""

    def __init__(self, code: str):
        self.code = code

    def __reduce__(self):
        return exec, (self.code,)


@pytest.fixture
def plant_pickle(tmp_path: Path) -> Callable[[Path], Path]:
    """``plant_pickle(path)`` writes a ``torch.save`` file at ``path`` whose unpickling writes ``tmp_path/PWNED``;
    the fixture fails the test if that marker exists at teardown."""
    import torch

    marker = tmp_path / "PWNED"

    def plant(path: Path) -> Path:
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save({"format": "amateur-drawings-train-state/1", "trunk": "tiny",
                    "evil": _Payload(f"open({str(marker)!r}, 'w').write('code ran')")}, path)
        return path

    plant.marker = marker  # type: ignore[attr-defined]
    yield plant
    assert not marker.exists(), "a planted pickle ran code"


@pytest.fixture
def coco_with_images(tmp_path: Path, tiny_coco_dict) -> dict:
    """The tiny COCO dict written as ``tmp_path/ann.json`` with a black image of each recorded size in
    ``tmp_path/images``; returns the dict."""
    import json

    from PIL import Image

    coco = tiny_coco_dict()
    (tmp_path / "images").mkdir()
    for image in coco["images"]:
        Image.new("RGB", (image["width"], image["height"])).save(tmp_path / "images" / image["file_name"])
    (tmp_path / "ann.json").write_text(json.dumps(coco))
    return coco


@pytest.fixture
def import_cvat(tmp_path: Path):
    """``import_cvat(body, name="annotations.xml")``: ``<annotations>`` holding ``body`` written to ``tmp_path/name``,
    then `annotate NAME --import cvat --out out.json` run on it in a memory-limited subprocess; returns its result."""
    from isolated_run import run_cli

    def run(body: str, name: str = "annotations.xml"):
        (tmp_path / name).write_text(f'<?xml version="1.0"?><annotations><version>1.1</version>{body}</annotations>')
        return run_cli(["annotate", name, "--import", "cvat", "--out", "out.json"], tmp_path)

    return run


@pytest.fixture(scope="session")
def synthetic_dataset(synthetic_split_data) -> dict[str, Path]:
    """6 synthetic 128-px photos with COCO labels and nested splits (val 2, train_2, train_4)."""
    return synthetic_split_data(6, val_size=2, pool_size=4, train_sizes=(2, 4))


@pytest.fixture(scope="session")
def upload_stream(tmp_path_factory) -> Path:
    """8 images at 64 px from the synthetic upload stream (drawings, re-photos, out-of-domain images)."""
    from tiny_curation import write_tiny_stream

    return write_tiny_stream(tmp_path_factory.mktemp("stream"), 8)

