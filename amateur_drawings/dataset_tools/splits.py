"""Splits for the paper's training-set-size experiments (Section 6), written as small shareable manifests.

The paper reviewed 2,500 "clean" images, fixed 500 of them as the validation set for every run and drew training
sets of 10 to 2,000 images from the remaining 2,000-image pool; a "noisy" run used every other image (177,666)
with its user-accepted annotations. Here:

* ``val``: ``val_size`` images drawn (seeded) from the clean candidates;
* ``train_pool``: the next ``pool_size`` clean images;
* ``train_<n>``: the first ``n`` images of a seeded permutation of the pool, so each smaller set is contained
  in every larger one;
* ``clean_pool``: ``val`` + ``train_pool`` (the paper's 2,500 row of Table 2);
* ``noisy_pool``: every image of the dataset except ``val``.

Each split is one JSON file of image ids plus a fingerprint of the dataset it was drawn from, so loading it
against a different annotation file fails clearly instead of training on the wrong images.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from pydantic import Field, field_validator

from amateur_drawings.config.base import StrictModel
from amateur_drawings.errors import SplitError
from amateur_drawings.util.fileio import atomic_write_json, read_json_file

SPLIT_FORMAT = "amateur-drawings-split/1"
PAPER_TRAIN_SIZES = (10, 100, 250, 500, 1000, 1500, 2000)
#: The index :func:`write_splits` writes beside the manifests.
INDEX_FILE = "index.json"


class SplitConfig(StrictModel):
    val_size: int = Field(500, ge=1, description="fixed validation set shared by every run")
    pool_size: int = Field(2000, ge=1, description="clean training pool the nested sets are drawn from")
    train_sizes: tuple[int, ...] = Field(PAPER_TRAIN_SIZES, description="sizes of the nested training sets")
    seed: int = 0

    @field_validator("train_sizes")
    @classmethod
    def _sizes_positive_and_sorted(cls, sizes: tuple[int, ...]) -> tuple[int, ...]:
        if any(size < 1 for size in sizes):
            raise ValueError("training set sizes must be positive")
        return tuple(sorted(set(sizes)))


def fit_to(config: SplitConfig, num_images: int) -> SplitConfig:
    """``config`` shrunk to a dataset of ``num_images`` (same val:pool proportion, sizes above the pool dropped);
    unchanged when the dataset is big enough. For small runs such as ``quickstart --num 24``."""
    needed = config.val_size + config.pool_size
    if num_images >= needed:
        return config
    if num_images < 2:
        raise SplitError(f"{num_images} image(s): at least 2 are needed for a validation and a training set")
    val_size = max(1, round(num_images * config.val_size / needed))
    pool_size = num_images - val_size
    sizes = tuple(s for s in config.train_sizes if s < pool_size) + (pool_size,)
    return config.model_copy(update={"val_size": val_size, "pool_size": pool_size, "train_sizes": tuple(sorted(set(sizes)))})


def ids_fingerprint(image_ids: Sequence[int]) -> str:
    """SHA-256 of the sorted image ids: identifies the dataset a split was drawn from."""
    ids = np.sort(np.asarray(list(image_ids), dtype=np.int64))
    return hashlib.sha256(ids.tobytes()).hexdigest()


@dataclass(frozen=True)
class Split:
    name: str
    image_ids: tuple[int, ...]
    dataset_fingerprint: str
    seed: int

    def to_dict(self) -> dict:
        return {
            "format": SPLIT_FORMAT,
            "name": self.name,
            "seed": self.seed,
            "dataset_fingerprint": self.dataset_fingerprint,
            "num_images": len(self.image_ids),
            "image_ids": list(self.image_ids),
        }


def make_splits(
    all_image_ids: Sequence[int], config: SplitConfig = SplitConfig(), clean_image_ids: Sequence[int] | None = None
) -> dict[str, Split]:
    """Draw every split. ``clean_image_ids`` restricts val and the pool to reviewed images (default: all)."""
    all_ids = [int(i) for i in all_image_ids]
    known = set(all_ids)
    clean = sorted(known) if clean_image_ids is None else sorted({int(i) for i in clean_image_ids})
    unknown = [i for i in clean if i not in known]
    if unknown:
        raise SplitError(f"{len(unknown)} clean image id(s) are not in the dataset, e.g. {unknown[:5]}")
    needed = config.val_size + config.pool_size
    if len(clean) < needed:
        raise SplitError(
            f"{len(clean)} clean images, but val_size {config.val_size} + pool_size {config.pool_size} = {needed} "
            "are needed; lower them (e.g. --val-size/--pool-size) or add images"
        )
    too_big = [size for size in config.train_sizes if size > config.pool_size]
    if too_big:
        raise SplitError(f"training set size(s) {too_big} exceed pool_size {config.pool_size}")
    fingerprint = ids_fingerprint(all_ids)
    # Two independent streams: one draws val/pool from the clean images, one orders the pool for nesting.
    rng_split, rng_nest = (np.random.default_rng([config.seed, stream]) for stream in (0, 1))
    order = rng_split.permutation(np.asarray(clean, dtype=np.int64))
    val = order[: config.val_size]
    pool = order[config.val_size : needed]
    nested = rng_nest.permutation(pool)

    def split(name: str, ids) -> Split:
        return Split(name, tuple(int(i) for i in ids), fingerprint, config.seed)

    val_set = set(val.tolist())
    splits = {
        "val": split("val", sorted(val.tolist())),
        "train_pool": split("train_pool", sorted(pool.tolist())),
        "clean_pool": split("clean_pool", sorted(order[:needed].tolist())),
        "noisy_pool": split("noisy_pool", [i for i in sorted(known) if i not in val_set]),
    }
    for size in config.train_sizes:
        splits[f"train_{size}"] = split(f"train_{size}", sorted(nested[:size].tolist()))
    return splits


def write_splits(splits: dict[str, Split], out_dir: str | os.PathLike, source: str = "") -> Path:
    """Write one ``<name>.json`` per split and an ``index.json`` listing them; returns the index path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    entries = {}
    for name, split in splits.items():
        atomic_write_json(out_dir / f"{name}.json", split.to_dict())
        entries[name] = {"file": f"{name}.json", "num_images": len(split.image_ids)}
    any_split = next(iter(splits.values()))
    index = {
        "format": SPLIT_FORMAT,
        "source": source,
        "seed": any_split.seed,
        "dataset_fingerprint": any_split.dataset_fingerprint,
        "splits": entries,
    }
    return atomic_write_json(out_dir / INDEX_FILE, index, indent=1)


def load_split(path: str | os.PathLike, dataset_image_ids: Sequence[int] | None = None) -> Split:
    """Read a split manifest; with ``dataset_image_ids``, check that it was drawn from that dataset."""
    path = Path(path)
    record = read_json_file(path, "split manifest", SplitError)
    if not isinstance(record, dict) or record.get("format") != SPLIT_FORMAT:
        raise SplitError(f"{path}: format: expected {SPLIT_FORMAT!r}, got {record.get('format') if isinstance(record, dict) else record!r}")
    ids = record.get("image_ids")
    if not isinstance(ids, list) or not all(isinstance(i, int) and not isinstance(i, bool) for i in ids):
        raise SplitError(f"{path}: image_ids: expected a list of integers")
    split = Split(str(record.get("name", path.stem)), tuple(ids), str(record.get("dataset_fingerprint", "")), int(record.get("seed", 0)))
    if dataset_image_ids is not None:
        known = {int(i) for i in dataset_image_ids}
        missing = [i for i in split.image_ids if i not in known]
        if missing:
            raise SplitError(f"{path}: {len(missing)} image id(s) are not in the dataset, e.g. {missing[:5]}")
        if split.dataset_fingerprint and split.dataset_fingerprint != ids_fingerprint(known):
            raise SplitError(
                f"{path}: dataset_fingerprint: drawn from a different annotation file (its image ids differ); "
                "re-run `amateur-drawings data split` on this file"
            )
    return split
