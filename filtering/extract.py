"""Embedding extraction: items (image files or COCO boxes) to sharded float32 arrays plus a manifest.

Layout of ``out_dir``:

- ``extract.json``: what made the embeddings (model fingerprint, resolution, ``l2_normalized``, shard size); a
  second run with anything different is refused rather than mixing shards;
- ``shard_NNNNN.npy`` ``(n, D)`` float32 and ``shard_NNNNN.json`` (the rows in it, image sizes, failures): shard
  ``k`` covers items ``k * shard_size ..``; shards on disk are skipped, so a killed run resumes;
- ``embeddings.npy`` ``(N, D)`` float32: every shard's rows in order, joined once all shards exist (a shard at a
  time, then the shards' arrays are deleted; their records stay); :func:`load_embeddings` memory-maps it, so the
  stages after read the rows they index, not the whole array;
- ``manifest.json``: one entry per embedded item in array order (``index``, the item, ``width``, ``height``),
  the failures (unreadable images, reported and skipped), and the facts above. :func:`load_embeddings` reads it.

Under ``torchrun`` each rank takes the shards ``k % WORLD_SIZE == RANK``; rank 0 writes the manifest once all
shards exist.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from pathlib import Path

import numpy as np
import torch
from amateur_drawings.util.progress import progress_bar

from amateur_drawings.errors import ConfigError, ImageLoadError
from amateur_drawings.util.fileio import atomic_path, atomic_write_json, read_json_file
from filtering.config import EngineConfig, ExtractConfig
from filtering.embed_model import build_trunk, eval_transform, grid_features
from filtering.engine import run_shards
from filtering.items import Item, load_crop
from training.weights import WeightsError, apply_state_dict, load_torch_file

logger = logging.getLogger(__name__)

META_FILE = "extract.json"
MANIFEST_FILE = "manifest.json"
ARRAY_FILE = "embeddings.npy"


def load_embedding_model(path: str | os.PathLike) -> tuple[torch.nn.Module, dict]:
    """The trunk saved by :func:`filtering.embed_train.save_embedding_model` (eval mode) and its metadata."""
    state = load_torch_file(path, what="embedding model",
                            required=("trunk", "trunk_state", "feature_dim", "resolution_px", "fingerprint"))
    try:
        trunk = build_trunk(state["trunk"])
    except ValueError as error:
        raise WeightsError(f"embedding model: {path}: field 'trunk': {error}") from error
    apply_state_dict(trunk, state["trunk_state"], what=f"embedding model {path}")
    trunk.eval()
    meta = {k: state[k] for k in ("trunk", "feature_dim", "resolution_px", "fingerprint")}
    return trunk, meta


def _shard_paths(out_dir: Path, shard: int) -> tuple[Path, Path]:
    return out_dir / f"shard_{shard:05d}.npy", out_dir / f"shard_{shard:05d}.json"


def _check_meta(out_dir: Path, meta: dict) -> None:
    path = out_dir / META_FILE
    if path.exists():
        existing = read_json_file(path, "embedding settings", ConfigError)
        if existing != meta:
            changed = sorted(k for k in set(existing) | set(meta) if existing.get(k) != meta.get(k))
            raise ConfigError(f"{path}: embeddings in this folder were made with other settings ({', '.join(changed)}"
                              f" differ); use a new output folder")
    else:
        atomic_write_json(path, meta, indent=1)


def _embed_shard(trunk: torch.nn.Module, images_dir: Path, items: list[Item], config: ExtractConfig,
                 resolution_px: int) -> tuple[np.ndarray, dict]:
    transform = eval_transform(resolution_px)
    rows, sizes, failures, features = [], [], [], []
    batch: list[torch.Tensor] = []

    def flush() -> None:
        if batch:
            with torch.inference_mode():
                out = grid_features(trunk, torch.stack(batch), config.pool_grid).float()
                if config.l2_normalize:
                    out = torch.nn.functional.normalize(out, dim=1)
            features.append(out.numpy())
            batch.clear()

    for item in items:
        source = item if config.crop_to_bbox else Item(item.row, item.file_name)
        try:
            crop, size = load_crop(images_dir, source, config.bbox_margin)
        except ImageLoadError as error:
            logger.warning("skipped unreadable image: %s", error)
            failures.append({"row": item.row, "file_name": item.file_name, "error": str(error)})
            continue
        rows.append(item.row)
        sizes.append(list(size))
        batch.append(transform(crop))
        if len(batch) >= config.batch_size:
            flush()
    flush()
    array = np.concatenate(features).astype(np.float32) if features else np.zeros((0, 0), np.float32)
    return array, {"rows": rows, "sizes_wh": sizes, "failures": failures}


_MODELS: dict[tuple[str, float], tuple[torch.nn.Module, dict]] = {}


def _cached_model(model_path: str | os.PathLike) -> tuple[torch.nn.Module, dict]:
    """:func:`load_embedding_model`, once per process and file version (the engine's workers run many shards)."""
    key = (str(model_path), os.stat(model_path).st_mtime)
    if key not in _MODELS:
        _MODELS.clear()
        _MODELS[key] = load_embedding_model(model_path)
    return _MODELS[key]


def embed_shard_task(model_path: str, images_dir: str, items: list[Item], config: ExtractConfig,
                     resolution_px: int) -> tuple[np.ndarray, dict]:
    """One shard's embeddings and record, wherever it runs (:mod:`filtering.engine`)."""
    if config.threads:
        torch.set_num_threads(config.threads)
    return _embed_shard(_cached_model(model_path)[0], Path(images_dir), items, config, resolution_px)


def extract_embeddings(model_path: str | os.PathLike, images_dir: str | os.PathLike, items: list[Item],
                       out_dir: str | os.PathLike, config: ExtractConfig = ExtractConfig(), progress: bool = True,
                       max_shards_this_call: int | None = None, engine: EngineConfig = EngineConfig()) -> Path | None:
    """Embed ``items``, a task per shard on ``engine`` (:mod:`filtering.engine`); returns the manifest path, or None
    when this rank is not 0 or ``max_shards_this_call`` stopped early (call again to go on)."""
    out_dir = Path(out_dir)
    images_dir = Path(images_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if config.threads:
        torch.set_num_threads(config.threads)
    _, model_meta = _cached_model(model_path)
    resolution_px = config.resolution_px or model_meta["resolution_px"]
    items_digest = hashlib.sha256(json.dumps([i.to_dict() for i in items]).encode()).hexdigest()[:16]
    meta = {"model_fingerprint": model_meta["fingerprint"], "trunk": model_meta["trunk"],
            "feature_dim": model_meta["feature_dim"] * config.pool_grid ** 2, "pool_grid": config.pool_grid,
            "resolution_px": resolution_px,
            "l2_normalized": config.l2_normalize, "crop_to_bbox": config.crop_to_bbox,
            "bbox_margin": config.bbox_margin, "shard_size": config.shard_size, "num_items": len(items),
            "items_digest": items_digest, "images_dir": str(images_dir)}
    _check_meta(out_dir, meta)
    if (out_dir / MANIFEST_FILE).exists() and (out_dir / ARRAY_FILE).exists():
        return out_dir / MANIFEST_FILE  # done before with these settings (checked above)
    rank, world = int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1))
    num_shards = max(1, -(-len(items) // config.shard_size))
    mine = [k for k in range(num_shards) if k % world == rank]
    todo = [k for k in mine if not _shard_paths(out_dir, k)[1].exists()]
    if max_shards_this_call is not None:
        todo = todo[:max_shards_this_call]
    with progress_bar(total=len(mine), initial=len(mine) - len(todo), desc=f"embed (rank {rank})", unit="shard",
                      disable=not progress) as bar:
        def write_shard(shard: int, result: tuple[np.ndarray, dict]) -> None:
            npy_path, json_path = _shard_paths(out_dir, shard)
            with atomic_path(npy_path) as tmp:
                np.save(tmp, result[0])
            atomic_write_json(json_path, result[1])  # written last: its presence marks the shard complete
            bar.update(1)

        tasks = [(k, (str(model_path), str(images_dir), items[k * config.shard_size:(k + 1) * config.shard_size],
                      config, resolution_px)) for k in todo]
        run_shards(engine.address, embed_shard_task, tasks, write_shard, "embed", engine.threads_per_worker)
    if any(not _shard_paths(out_dir, k)[1].exists() for k in mine):
        return None  # max_shards_this_call stopped early
    if rank != 0:
        return None
    while not all(_shard_paths(out_dir, k)[1].exists() for k in range(num_shards)):
        time.sleep(2.0)  # other ranks still working
    return write_manifest(out_dir, items, meta, num_shards)


def write_manifest(out_dir: Path, items: list[Item], meta: dict, num_shards: int) -> Path:
    """The shards' rows as one memory-mappable ``embeddings.npy`` (copied a shard at a time, then the shards' arrays
    deleted; their records stay) and ``manifest.json``, written last."""
    entries, failures, index = [], [], 0
    for shard in range(num_shards):
        info = read_json_file(_shard_paths(out_dir, shard)[1], "embedding shard record", ConfigError)
        failures += info["failures"]
        for offset, (row, (width, height)) in enumerate(zip(info["rows"], info["sizes_wh"])):
            entries.append({"index": index, "shard": shard, "offset": offset, **items[row].to_dict(),
                            "width": width, "height": height})
            index += 1
    with atomic_path(out_dir / ARRAY_FILE) as tmp:
        target = np.lib.format.open_memmap(tmp, mode="w+", dtype=np.float32, shape=(len(entries), meta["feature_dim"]))
        start = 0
        for shard in range(num_shards):
            array = np.load(_shard_paths(out_dir, shard)[0], mmap_mode="r")
            if array.size:
                if array.shape[1] != meta["feature_dim"]:
                    raise ConfigError(f"{_shard_paths(out_dir, shard)[0]}: {array.shape[1]} features, the model "
                                      f"gives {meta['feature_dim']}; delete {out_dir} and extract again")
                target[start:start + len(array)] = array
                start += len(array)
        target.flush()
        del target
    manifest = {**meta, "num_shards": num_shards, "num_embedded": len(entries), "num_failed": len(failures),
                "entries": entries, "failures": failures}
    digest = hashlib.sha256(json.dumps(manifest, sort_keys=True).encode()).hexdigest()[:16]
    manifest["embedding_id"] = digest
    path = atomic_write_json(out_dir / MANIFEST_FILE, manifest)
    for shard in range(num_shards):
        _shard_paths(out_dir, shard)[0].unlink(missing_ok=True)  # embeddings.npy holds them now
    return path


def load_embeddings(out_dir: str | os.PathLike) -> tuple[np.ndarray, dict]:
    """``(N, D)`` float32 embeddings in manifest order, memory-mapped read-only (rows are read from disk as they are
    indexed), and the manifest (``entries[i]`` describes row ``i``)."""
    out_dir = Path(out_dir)
    path = out_dir / MANIFEST_FILE
    if not path.exists():
        raise ConfigError(f"{path}: no embedding manifest; run `amateur-drawings filter embed` first")
    manifest = read_json_file(path, "embedding manifest", ConfigError)
    if (out_dir / ARRAY_FILE).exists():
        array = np.load(out_dir / ARRAY_FILE, mmap_mode="r")
    else:  # a folder written before the shards were joined into one file
        arrays = [np.load(_shard_paths(out_dir, k)[0]) for k in range(manifest["num_shards"])]
        arrays = [a for a in arrays if a.size]
        array = np.concatenate(arrays) if arrays else np.zeros((0, manifest["feature_dim"]), np.float32)
    if array.shape[0] != manifest["num_embedded"]:
        raise ConfigError(f"{out_dir}: the embeddings hold {array.shape[0]} rows but the manifest lists "
                          f"{manifest['num_embedded']}")
    return array, manifest
