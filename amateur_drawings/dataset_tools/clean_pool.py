"""Clean-pool review: how the paper built its 2,500 "clean" images, as a page a reviewer works through.

The paper drew its validation set and training pool from images whose user-accepted annotations a person had
checked. :func:`write_clean_review` writes keyboard-driven review pages (built by :mod:`amateur_drawings.review`)
showing each image with its mask, box and joints; the reviewer accepts (``a``) or rejects with the paper's reasons
(``1``-``4``) plus a note (``t``). :func:`import_clean_decisions` appends exported decisions to
``decisions.jsonl`` (refusing another review's file, never duplicating one), and :func:`finalize_clean_pool`
writes ``clean_pool.json`` — a split manifest of the accepted ids that ``amateur-drawings data split --clean-ids``
consumes — plus a summary of rejection reasons (``rejections.json`` and ``.md``). Nothing in the dataset changes.
"""

from __future__ import annotations

import hashlib
import html
import json
import os
from pathlib import Path
from typing import Sequence

from amateur_drawings.coco import CocoDataset
from amateur_drawings.errors import AmateurDrawingsError, ImageLoadError
from amateur_drawings.util.fileio import atomic_write_json, atomic_write_text, read_json_file
from amateur_drawings.images.load import image_path
from amateur_drawings.review import (Card, Choice, DecisionError, PageSpec, choice_checker, import_decisions,
                                     read_decision_log, thumbnail_data_uri, write_review_page)
from amateur_drawings.dataset_tools.splits import Split, ids_fingerprint

#: The paper's reasons for rejecting an image's user-accepted annotation from the clean pool.
CLEAN_REASONS: tuple[tuple[str, str], ...] = (
    ("mask_misses_figure", "Mask misses part of the figure"),
    ("mask_includes_background", "Mask includes background"),
    ("limbs_fused", "Limbs fused together"),
    ("joints_off_figure", "Joints not on the figure"),
)
REASON_NAMES = tuple(name for name, _ in CLEAN_REASONS)
REVIEW_FILE = "review.json"
LOG_FILE = "decisions.jsonl"
CLEAN_POOL_FILE = "clean_pool.json"
FORMAT = "amateur-drawings-clean-review/1"


def _spec(review_id: str, batch: int, files: str = "") -> PageSpec:
    return PageSpec(kind="clean", run_id=review_id, key_name="image_id", batch=batch,
                    decisions=(Choice("a", "accept"),),
                    reasons=tuple(Choice(str(n + 1), name, label) for n, (name, label) in enumerate(CLEAN_REASONS)),
                    reason_decision="reject", note=True, files_fingerprint=files)


def files_fingerprint(dataset: CocoDataset, image_ids: Sequence[int], images_dir: str | os.PathLike | None = None) -> str:
    """The reviewed images as files: id, file name, recorded width x height and (with ``images_dir``) the file's
    size in bytes. Two datasets that share ids but not images get different fingerprints."""
    digest = hashlib.sha256()
    for image_id in sorted(int(i) for i in image_ids):
        record = dataset.image(image_id)
        size_bytes = None
        if images_dir is not None:
            try:
                size_bytes = image_path(images_dir, record.file_name).stat().st_size
            except (OSError, ImageLoadError):
                size_bytes = None
        digest.update(json.dumps([image_id, record.file_name, int(record.width), int(record.height), size_bytes],
                                 ensure_ascii=False).encode("utf-8") + b"\n")
    return digest.hexdigest()[:16]


def review_id_for(dataset: CocoDataset, image_ids: Sequence[int], files: str = "") -> str:
    """Names one review: the dataset's image ids, the reviewed ids and their files (:func:`files_fingerprint`)."""
    digest = hashlib.sha256(ids_fingerprint(dataset.image_ids).encode() + ids_fingerprint(image_ids).encode()
                            + files.encode())
    return digest.hexdigest()[:16]


def write_clean_review(dataset: CocoDataset, images_dir: str | os.PathLike, out_dir: str | os.PathLike,
                       image_ids: Sequence[int] | None = None, batch_size: int = 100, tile_size: int = 320,
                       progress: bool = False) -> dict:
    """Write ``batch_NNN.html`` pages and ``review.json`` into ``out_dir``; returns the review record."""
    from amateur_drawings.viz.overlays import image_caption, render_tile

    ids = list(dataset.image_ids) if image_ids is None else [int(i) for i in image_ids]
    known = set(dataset.image_ids)
    unknown = [i for i in ids if i not in known]
    if unknown:
        raise AmateurDrawingsError(f"{dataset.source}: {len(unknown)} image id(s) to review are not in the "
                                   f"dataset, e.g. {unknown[:5]}")
    if not ids:
        raise AmateurDrawingsError(f"{dataset.source}: no images to review")
    if batch_size < 1:
        raise AmateurDrawingsError(f"batch_size must be at least 1, got {batch_size}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = files_fingerprint(dataset, ids, images_dir)
    review_id = review_id_for(dataset, ids, files)
    batches = [ids[start:start + batch_size] for start in range(0, len(ids), batch_size)]
    iterator = enumerate(batches)
    if progress:
        from amateur_drawings.util.progress import progress_bar
        iterator = progress_bar(iterator, total=len(batches), desc="review pages", unit="page")
    pages = []
    for number, batch_ids in iterator:
        cards = []
        for image_id in batch_ids:
            tile = render_tile(dataset, images_dir, image_id, tile_size)
            record = dataset.image(image_id)
            caption = image_caption(image_id, len(dataset.annotation_rows(image_id)), record.attributes)
            lines = caption.splitlines()
            cards.append(Card(image_id, lines[0] if lines else f"image {image_id}",
                              f'<img src="{thumbnail_data_uri(tile, tile_size, 85)}" alt="image {image_id}">'
                              + "".join(f'<div class="group">{html.escape(line)}</div>' for line in lines[1:])))
        name = f"batch_{number:03d}.html"
        write_review_page(out_dir / name, f"Clean-pool review {review_id} batch {number}",
                          _spec(review_id, number, files), cards)
        pages.append({"file": name, "image_ids": batch_ids})
    record = {"format": FORMAT, "review_id": review_id, "annotations": str(dataset.source),
              "dataset_fingerprint": ids_fingerprint(dataset.image_ids), "files_fingerprint": files,
              "num_images": len(ids),
              "reasons": [{"name": n, "label": label} for n, label in CLEAN_REASONS], "batches": pages}
    atomic_write_json(out_dir / REVIEW_FILE, record, indent=1)
    return record


def read_review(review_dir: str | os.PathLike) -> dict:
    path = Path(review_dir) / REVIEW_FILE
    if not path.is_file():
        raise DecisionError(f"{path}: no clean-pool review here (run `amateur-drawings data review` first)")
    record = read_json_file(path, "clean-pool review record", DecisionError)
    if not isinstance(record, dict) or record.get("format") != FORMAT:
        raise DecisionError(f"{path}: format: expected {FORMAT!r}")
    return record


def _reviewed_ids(record: dict) -> list[int]:
    return [i for batch in record["batches"] for i in batch["image_ids"]]


def import_clean_decisions(review_dir: str | os.PathLike, export_paths: Sequence[str | os.PathLike]) -> int:
    """Append the decisions of exported pages to ``decisions.jsonl``; returns how many were appended."""
    record = read_review(review_dir)
    check = choice_checker("image_id", _reviewed_ids(record), ("accept", "reject"),
                           f"an image of clean-pool review {record['review_id']}", reasons=REASON_NAMES,
                           needs_reason="reject")
    return sum(import_decisions(path, kind="clean", run_id=record["review_id"], what="clean-pool review",
                                id_field="review_id", key_name="image_id", check=check,
                                log_path=Path(review_dir) / LOG_FILE,
                                files_fingerprint=record.get("files_fingerprint")) for path in export_paths)


def finalize_clean_pool(review_dir: str | os.PathLike) -> dict:
    """Write ``clean_pool.json`` (the accepted ids, as a split manifest) and the rejection summary."""
    review_dir = Path(review_dir)
    record = read_review(review_dir)
    latest = read_decision_log(review_dir / LOG_FILE, "review_id", record["review_id"], "image_id")
    reviewed = _reviewed_ids(record)
    accepted = sorted(i for i in reviewed if latest.get(i, {}).get("decision") == "accept")
    rejected = [latest[i] for i in reviewed if latest.get(i, {}).get("decision") == "reject"]
    split = Split("clean_reviewed", tuple(accepted), record["dataset_fingerprint"], 0)
    atomic_write_json(review_dir / CLEAN_POOL_FILE, split.to_dict())
    mentions = {name: sum(name in r["reasons"] for r in rejected) for name in REASON_NAMES}
    summary = {"review_id": record["review_id"], "reviewed": len(reviewed), "decided": len(latest),
               "undecided": len(reviewed) - len(latest), "accepted": len(accepted), "rejected": len(rejected),
               "reasons": [{"reason": name, "label": label, "images": mentions[name],
                            "share_of_rejected": mentions[name] / len(rejected) if rejected else 0.0}
                           for name, label in CLEAN_REASONS],
               "notes": [{"image_id": r["image_id"], "note": r["note"]} for r in latest.values() if r.get("note")],
               "clean_pool": CLEAN_POOL_FILE}
    atomic_write_json(review_dir / "rejections.json", summary, indent=1)
    lines = [f"# Clean-pool review {record['review_id']}", "",
             f"{summary['reviewed']} images reviewed: {summary['accepted']} accepted, {summary['rejected']} "
             f"rejected, {summary['undecided']} undecided. Accepted ids: `{CLEAN_POOL_FILE}`.", "",
             "| reason | rejected images | share of rejections |", "|---|---:|---:|"]
    lines += [f"| {r['label']} | {r['images']} | {100 * r['share_of_rejected']:.1f}% |" for r in summary["reasons"]]
    atomic_write_text(review_dir / "rejections.md", "\n".join(lines) + "\n")
    return summary
