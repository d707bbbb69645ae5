"""The main job on the embedded default dataset: synthesise, validate, describe, split and show.

Every step writes into one output folder and is skipped on a second run when its output is already there for the
same resolved config (the synthetic generator itself resumes image by image).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

from pydantic import Field

from amateur_drawings.config import ResolvedConfig, StrictModel, dump_resolved
from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.util.fileio import atomic_write_json, atomic_write_text, read_json_file
from amateur_drawings.dataset_tools.splits import SplitConfig
from amateur_drawings.synth import SynthConfig

log = logging.getLogger(__name__)


class GalleryConfig(StrictModel):
    num: int = Field(16, ge=1)
    columns: int = Field(4, ge=1)
    tile_size_px: int = Field(256, ge=64)
    seed: int = 0


class ChainConfig(StrictModel):
    """What the quickstart runs after the data steps (``amateur-drawings quickstart --data-only`` skips it): a small
    training-set-size sweep, its animation-success evaluation, Tables 1 and 2, the ONNX export of its best models,
    animations made with them, and the report."""

    enabled: bool = True
    #: The sweep config (relative paths: from the working directory, then from the toolkit's folder); its data and
    #: split paths are set to the quickstart's own.
    sweep_config: str = "configs/sweep/quickstart.yaml"
    sweep_overrides: tuple[str, ...] = ()
    #: Motion of the animations (a built-in name or a BVH file).
    motion: str = "zombie"
    #: Validation photos animated through the exported models, and real sample characters animated from their folders
    #: (shipped in ``amateur_drawings/sample_data/characters``).
    num_photos: int = Field(1, ge=0)
    characters: tuple[str, ...] = ("char1",)
    max_frames: int | None = Field(100, ge=1)


class QuickstartConfig(StrictModel):
    num_images: int = Field(200, ge=1)
    seed: int = 0
    workers: int = Field(2, ge=1)
    noisy: bool = True
    synth: SynthConfig = SynthConfig()
    splits: SplitConfig = SplitConfig(val_size=40, pool_size=160, train_sizes=(10, 50, 100, 160))
    gallery: GalleryConfig = GalleryConfig()
    chain: ChainConfig = ChainConfig()


@dataclass(frozen=True)
class QuickstartResult:
    out_dir: Path
    annotations: Path
    images_dir: Path
    validation_report: Path
    stats_markdown: Path
    splits_index: Path
    gallery: Path
    report: Path
    reused: tuple[str, ...]


def run_quickstart(out_dir: str | os.PathLike, resolved: ResolvedConfig) -> QuickstartResult:
    from amateur_drawings.coco import load_coco
    from amateur_drawings.images.files import check_image_files, summarize
    from amateur_drawings.dataset_tools.splits import fit_to, make_splits, write_splits
    from amateur_drawings.dataset_tools.stats import dataset_stats, write_stats
    from amateur_drawings.synth import write_dataset
    from amateur_drawings.viz.overlays import render_dataset_gallery

    config: QuickstartConfig = resolved.model
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stamp_path = out_dir / "done.json"
    results_key = _results_key(resolved)
    done = _read_stamp(stamp_path, results_key)
    reused = []

    def step(name: str) -> bool:
        """True when the step must run; records reuse otherwise."""
        if name in done:
            reused.append(name)
            return False
        return True

    def finish(name: str) -> None:
        done.add(name)
        atomic_write_json(stamp_path, {"results_sha256": results_key, "done": sorted(done)})

    dump_resolved(resolved, out_dir)
    data_dir = out_dir / "data"
    annotations = data_dir / "annotations.json"
    images_dir = data_dir / "images"
    if step("synth"):
        write_dataset(data_dir, config.num_images, seed=config.seed, workers=config.workers, config=config.synth,
                      noisy=config.noisy)
        finish("synth")

    validation_report = out_dir / "validation.json"
    dataset = load_coco(annotations)  # strict: the generator's output must be valid
    if step("validate"):
        statuses = check_image_files(dataset, images_dir)
        report = {"annotations": str(annotations), "num_images": len(dataset),
                  "num_annotations": dataset.num_annotations, "problems": [], "image_files": summarize(statuses)}
        noisy_path = data_dir / "annotations_noisy.json"
        if noisy_path.exists():
            # User-accepted style labels may be bad on purpose (a box jittered past the page edge): report, don't fail.
            noisy = load_coco(noisy_path, lenient=True)
            report["noisy_annotations"] = {"path": str(noisy_path), "num_annotations": noisy.num_annotations,
                                           "skipped": [p.to_dict() for p in noisy.skipped]}
        atomic_write_json(validation_report, report, indent=1)
        finish("validate")

    stats_md = out_dir / "stats.md"
    if step("stats"):
        write_stats(dataset, out_dir)
        finish("stats")

    splits_index = out_dir / "splits" / "index.json"
    if step("splits"):
        split_config = fit_to(config.splits, len(dataset))
        if split_config != config.splits:
            log.warning("%d images: splits shrunk to val %d, pool %d, sizes %s", len(dataset), split_config.val_size,
                        split_config.pool_size, list(split_config.train_sizes))
        write_splits(make_splits(dataset.image_ids, split_config), splits_index.parent, source=str(annotations))
        finish("splits")

    gallery = out_dir / "gallery.png"
    if step("gallery"):
        render_dataset_gallery(dataset, images_dir, gallery, num=config.gallery.num, seed=config.gallery.seed,
                               columns=config.gallery.columns, tile_size=config.gallery.tile_size_px)
        finish("gallery")

    report = out_dir / "report.md"
    stats = dataset_stats(dataset)
    validation = read_json_file(validation_report, "validation report")
    atomic_write_text(report, _report_markdown(out_dir, resolved, stats, validation))
    return QuickstartResult(out_dir, annotations, images_dir, validation_report, stats_md, splits_index, gallery,
                            report, tuple(reused))


def _results_key(resolved: ResolvedConfig) -> str:
    """Hash of the settings that change the data steps' results: the resolved tree without ``workers`` (output is
    identical for any worker count) and ``chain`` (the later steps keep their own records of what they were made
    from), so a rerun with another ``--workers`` or chain setting reuses the finished data steps."""
    import hashlib

    from amateur_drawings.config import canonical_json

    tree = {key: value for key, value in resolved.tree.items() if key not in ("workers", "chain")}
    return hashlib.sha256(canonical_json(tree).encode("utf-8")).hexdigest()


def _read_stamp(path: Path, config_sha256: str) -> set[str]:
    try:
        stamp = read_json_file(path, "quickstart stamp")
    except AmateurDrawingsError:  # none yet, or damaged: every step runs again
        return set()
    if stamp.get("results_sha256") != config_sha256:
        log.warning("%s: config changed since the last run; recomputing every step", path)
        return set()
    return set(stamp.get("done", []))


def _report_markdown(out_dir: Path, resolved: ResolvedConfig, stats: dict, validation: dict) -> str:
    files = validation.get("image_files", {})
    lines = [
        "# amateur-drawings quickstart",
        "",
        f"Config sha256 `{resolved.sha256[:16]}`, resolved in `config.resolved.yaml`.",
        "",
        f"- synthetic dataset: `data/annotations.json` ({stats['num_images']} images, "
        f"{stats['num_annotations']} figures), images in `data/images/`",
        f"- validation: {len(validation.get('problems', []))} problems; image files: "
        + ", ".join(f"{k} {v}" for k, v in files.items()),
        f"- noisy (user-accepted style) labels: `data/annotations_noisy.json`, "
        f"{len(validation.get('noisy_annotations', {}).get('skipped', []))} records fail validation",
        "- statistics: `stats.md`, `stats.json`",
        "- splits: `splits/index.json`",
        "- gallery: `gallery.png`",
        "",
        "![gallery](gallery.png)",
        "",
    ]
    stats_md = (out_dir / "stats.md").read_text() if (out_dir / "stats.md").exists() else ""
    return "\n".join(lines) + stats_md
