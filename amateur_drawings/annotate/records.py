"""What travels between the editor page and its server, and the record of what a person changed.

Masks travel as row-major run lengths (``[zeros, ones, zeros, ...]`` over ``mask.ravel()``, starting with a run of
zeros): exact, a few lines in JavaScript, and small for figure masks. Each saved annotation carries
``edits`` = ``{"bbox": bool, "mask": bool, "keypoints": bool}``, the same kind of record as the synthetic
label-noise flags (``noise`` in ``annotations_noisy.json``, :mod:`amateur_drawings.synth.label_noise`), so the
paper's "how often were user annotations edited" can be counted on any corrected set (``data stats``).
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.safety.limits import check_image_size

#: The annotation key holding what a person changed in the editor.
EDITS_KEY = "edits"
EDIT_PARTS = ("bbox", "mask", "keypoints")


class AnnotateError(AmateurDrawingsError):
    """The editor cannot open its input or cannot save a correction."""


class StaleSaveError(AnnotateError):
    """A page saved over work newer than the one it loaded (another tab, another editor, another program)."""


def mask_to_runs(mask: np.ndarray) -> list[int]:
    """Row-major run lengths of a bool ``(H, W)`` mask, starting with a (possibly empty) run of zeros."""
    flat = np.asarray(mask, dtype=bool).ravel()
    if flat.size == 0:
        return []
    change = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    bounds = np.concatenate([[0], change, [flat.size]])
    runs = np.diff(bounds).tolist()
    return runs if not flat[0] else [0] + runs


def runs_to_mask(runs: object, height: int, width: int, where: str) -> np.ndarray:
    """Inverse of :func:`mask_to_runs`; :class:`AnnotateError` (naming ``where``) when the runs do not cover
    exactly ``height * width`` pixels, checked on exact integers before anything is allocated (a run list whose
    int64 sum wraps round to the right total must not reach ``np.repeat``)."""
    check_image_size(width, height, where, "mask")
    if not isinstance(runs, list) or not all(isinstance(r, int) and not isinstance(r, bool) and r >= 0 for r in runs):
        raise AnnotateError(f"{where}: mask must be a list of non-negative integer run lengths")
    total = sum(runs)  # Python integers: no wrap-round
    if total != height * width:
        shown = f"{total}" if total < 10 ** 30 else f"more than 10^30"
        raise AnnotateError(f"{where}: mask runs cover {shown} pixels, the image has {width}x{height} = "
                            f"{height * width}")
    lengths = np.asarray(runs, dtype=np.int64)  # every run is at most height * width here
    values = (np.arange(len(lengths)) % 2).astype(bool)
    return np.repeat(values, lengths).reshape(height, width)


def edit_counts(annotation_extras: Iterable[dict], key: str = EDITS_KEY) -> dict:
    """How many annotations carry a ``key`` record (``edits`` from the editor, ``noise`` from the synthetic
    label noise), and how many of those had each part changed (a part is changed when its flag is truthy)."""
    records = [extra[key] for extra in annotation_extras if isinstance((extra or {}).get(key), dict)]
    counts = {"reviewed": len(records)}
    for part in EDIT_PARTS:
        counts[part] = sum(bool(record.get(part)) for record in records)
    counts["any"] = sum(any(bool(record.get(part)) for part in EDIT_PARTS) for record in records)
    return counts
