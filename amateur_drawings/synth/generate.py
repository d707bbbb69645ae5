"""Writes a synthetic dataset as standard COCO: ``images/NNNNNN.jpg``, ``annotations.json`` and, with label
noise on, ``annotations_noisy.json`` (the same figures with "user-accepted" edits, see :mod:`.label_noise`).

Layout of ``OUT_DIR``::

    synth_config.json          resolved config, its hash and the seed (a restart must match them)
    images/000000.jpg ...      the photos
    parts/000000.json ...      per-index sidecar: image record + exact and noisy annotations
    annotations.json           written last, atomically, from the sidecars
    annotations_noisy.json     idem, when ``noisy=True``

Resuming: an index is done when its sidecar exists, names this config hash and seed, and its image exists.
The image is written before the sidecar (both atomically), so a killed run leaves at worst an image with no
sidecar, which is simply made again.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from pathlib import Path

import cv2
import numpy as np
from amateur_drawings.util.progress import progress_bar

from amateur_drawings.coco.schema import CATEGORY_ID, category_dict
from amateur_drawings.errors import ConfigError
from amateur_drawings.images.jpeg import encode_jpeg
from amateur_drawings.util.fileio import atomic_write_bytes, atomic_write_json, read_json_file
from amateur_drawings.synth.config import SynthConfig
from amateur_drawings.synth.label_noise import apply_label_noise
from amateur_drawings.coco.masks import mask_to_polygon
from amateur_drawings.synth.sample import SynthSample, generate_sample

logger = logging.getLogger(__name__)

ANNOTATIONS_FILE = "annotations.json"
NOISY_ANNOTATIONS_FILE = "annotations_noisy.json"
CONFIG_FILE = "synth_config.json"
IMAGE_DIR = "images"
PART_DIR = "parts"


def image_file_name(index: int) -> str:
    return f"{index:06d}.jpg"


def _rounded(values, digits: int = 2) -> list[float]:
    return [round(float(v), digits) for v in np.asarray(values).ravel()]


def _keypoint_list(keypoints: np.ndarray) -> list:
    flat = []
    for x, y, v in np.asarray(keypoints, dtype=np.float64):
        flat.extend([round(float(x), 2), round(float(y), 2), int(v)])
    return flat


def _annotation(mask: np.ndarray, polygon: np.ndarray, bbox_xywh: np.ndarray, keypoints: np.ndarray) -> dict:
    return {
        "category_id": CATEGORY_ID,
        "bbox": _rounded(bbox_xywh),
        "area": float(mask.sum()),
        "iscrowd": 0,
        "segmentation": [_rounded(polygon)],
        "keypoints": _keypoint_list(keypoints),
        "num_keypoints": int((np.asarray(keypoints)[:, 2] > 0).sum()),
    }


def sample_records(sample: SynthSample, config: SynthConfig) -> dict:
    """The sidecar content of one sample: its image record and its exact and noisy annotations (no ids yet)."""
    height, width = sample.image.shape[:2]
    exact, noisy = [], []
    noise_rng = np.random.default_rng([sample.seed, sample.index, 1])
    for figure in sample.figures:
        record = _annotation(figure.mask, figure.polygon, figure.bbox_xywh, figure.keypoints)
        record["attributes"] = figure.attributes
        exact.append(record)
        label = apply_label_noise(figure.mask, figure.keypoints, figure.bbox_xywh, noise_rng, config.label_noise,
                                  image_size=(width, height))
        polygon = figure.polygon if label.edits["mask"] is False else mask_to_polygon(label.mask)
        noisy_record = _annotation(label.mask, polygon, label.bbox_xywh, label.keypoints)
        noisy_record["noise"] = label.edits
        noisy.append(noisy_record)
    attributes = dict(sample.attributes)
    attributes["figures"] = [figure.attributes for figure in sample.figures]
    return {
        "image": {"file_name": image_file_name(sample.index), "width": int(width), "height": int(height),
                  "attributes": attributes},
        "annotations": exact,
        "noisy_annotations": noisy,
    }


def _make_index(task: tuple[str, int, int, SynthConfig, str]) -> int:
    """Generate one index and write its image, then its sidecar (top level so that spawned workers find it)."""
    out_dir, index, seed, config, config_hash = task
    out = Path(out_dir)
    sample = generate_sample(index, seed, config)
    atomic_write_bytes(out / IMAGE_DIR / image_file_name(index), encode_jpeg(sample.image, int(sample.attributes["jpeg_quality"])))
    part = {"index": index, "seed": seed, "config_hash": config_hash, **sample_records(sample, config)}
    atomic_write_json(out / PART_DIR / f"{index:06d}.json", part)
    return index


def _init_worker() -> None:
    # One process per core: OpenCV's own thread pool would only oversubscribe.
    cv2.setNumThreads(1)


def _load_part(out: Path, index: int, seed: int, config_hash: str) -> dict | None:
    path = out / PART_DIR / f"{index:06d}.json"
    if not path.is_file() or not (out / IMAGE_DIR / image_file_name(index)).is_file():
        return None
    try:
        part = read_json_file(path, "generator part", ConfigError)
    except ConfigError:  # damaged: the sample is made again
        return None
    if part.get("config_hash") != config_hash or part.get("seed") != seed or part.get("index") != index:
        return None
    return part


def _check_run_config(out: Path, seed: int, config: SynthConfig, config_hash: str) -> None:
    path = out / CONFIG_FILE
    if path.is_file():
        try:
            previous = read_json_file(path, "generator run record", ConfigError)
        except ConfigError as error:
            raise ConfigError(f"{error}; remove it or use a fresh output folder") from None
        if previous.get("config_hash") != config_hash or previous.get("seed") != seed:
            raise ConfigError(
                f"{path}: this folder holds a dataset made with seed {previous.get('seed')} and config hash "
                f"{previous.get('config_hash')}, not seed {seed} and hash {config_hash}; use a fresh output folder")
        return
    atomic_write_json(path, {"seed": seed, "config_hash": config_hash, "config": config.model_dump(mode="json")},
                      indent=2)


def assemble_coco(parts: list[dict], seed: int, config_hash: str, noisy: bool) -> dict:
    """One COCO dict from the sidecars, ids in index order (image id = index + 1)."""
    images, annotations = [], []
    next_id = 1
    key = "noisy_annotations" if noisy else "annotations"
    for part in parts:
        image_id = part["index"] + 1
        images.append({"id": image_id, **part["image"]})
        for record in part[key]:
            annotations.append({"id": next_id, "image_id": image_id, **record})
            next_id += 1
    description = "Synthetic photos of children's drawings" + (" (user-accepted label noise)" if noisy else "")
    return {
        "info": {"description": description, "version": "1", "seed": seed, "config_hash": config_hash},
        "licenses": [],
        "categories": [category_dict()],
        "images": images,
        "annotations": annotations,
    }


def write_dataset(out_dir: str | os.PathLike, num: int, seed: int = 0, workers: int = 1,
                  config: SynthConfig = SynthConfig(), noisy: bool = True, progress: bool = True) -> Path:
    """Generate images ``0 .. num-1`` of dataset ``seed`` into ``out_dir``; returns the annotations path.

    Indices already complete on disk are skipped, so an interrupted call can simply be repeated. The output
    does not depend on ``workers``.
    """
    if num < 0:
        raise ValueError(f"num must be >= 0, got {num}")
    out = Path(out_dir)
    (out / IMAGE_DIR).mkdir(parents=True, exist_ok=True)
    (out / PART_DIR).mkdir(parents=True, exist_ok=True)
    config_hash = config.config_hash()
    _check_run_config(out, seed, config, config_hash)

    parts: dict[int, dict] = {}
    for index in range(num):
        part = _load_part(out, index, seed, config_hash)
        if part is not None:
            parts[index] = part
    todo = [index for index in range(num) if index not in parts]
    if parts:
        logger.info("%s: %d of %d images already complete, generating %d", out, len(parts), num, len(todo))
    tasks = [(str(out), index, seed, config, config_hash) for index in todo]
    with progress_bar(total=num, initial=num - len(todo), desc="synth", unit="img", disable=not progress) as bar:
        if workers <= 1 or len(tasks) <= 1:
            for task in tasks:
                _make_index(task)
                bar.update(1)
        else:
            context = multiprocessing.get_context("spawn")
            chunk = max(1, min(8, len(tasks) // (workers * 4)))
            with context.Pool(workers, initializer=_init_worker) as pool:
                for _ in pool.imap_unordered(_make_index, tasks, chunksize=chunk):
                    bar.update(1)
    for index in todo:
        part = _load_part(out, index, seed, config_hash)
        if part is None:
            raise RuntimeError(f"{out / PART_DIR}: sidecar of image {index} missing after generation")
        parts[index] = part
    ordered = [parts[index] for index in range(num)]
    if noisy:
        atomic_write_json(out / NOISY_ANNOTATIONS_FILE, assemble_coco(ordered, seed, config_hash, noisy=True))
    path = atomic_write_json(out / ANNOTATIONS_FILE, assemble_coco(ordered, seed, config_hash, noisy=False))
    return path


__all__ = ["ANNOTATIONS_FILE", "NOISY_ANNOTATIONS_FILE", "assemble_coco", "image_file_name", "sample_records", "write_dataset"]
