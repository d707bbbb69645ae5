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


@pytest.fixture(scope="session")
def synthetic_data(tmp_path_factory) -> dict[str, Path]:
    """8 synthetic 128-px photos with COCO labels (clean and noisy) and nested splits: val 3, train_2 and train_5."""
    from amateur_drawings.coco import load_coco
    from amateur_drawings.splits import SplitConfig, make_splits, write_splits
    from amateur_drawings.synth import SynthConfig, write_dataset

    root = tmp_path_factory.mktemp("synthetic")
    config = SynthConfig.model_validate({"photo": {"image_long_side_px": 128}})
    annotations = write_dataset(root / "data", 8, seed=0, config=config, progress=False)
    dataset = load_coco(annotations)
    write_splits(make_splits(dataset.image_ids, SplitConfig(val_size=3, pool_size=5, train_sizes=(2, 5))),
                 root / "splits")
    return {"annotations": annotations, "noisy_annotations": root / "data" / "annotations_noisy.json",
            "images_dir": root / "data" / "images", "splits_dir": root / "splits", "root": root}


@pytest.fixture
def data_overrides(synthetic_data) -> list[str]:
    return [f"data.annotations={synthetic_data['annotations']}", f"data.images_dir={synthetic_data['images_dir']}",
            f"data.splits_dir={synthetic_data['splits_dir']}", "data.train_size=2"]
