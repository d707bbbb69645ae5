"""Pretrained weights from local files only: a state-dict file, its checksum, and loading it with a clear report.

Nothing here downloads. A :class:`WeightsFile` names a torchvision state-dict ``.pth`` on disk (the file
torchvision's ``weights=...`` would have fetched; see docs/training.md, "Pretrained weights") and optionally its
SHA-256. ``sha256`` may be the full 64 hex digits or a prefix of at least 8: torchvision's file names end in the
first 8 hex digits of the file's SHA-256 (``resnet50-0676ba61.pth``), which is what ``torch.hub``'s ``check_hash``
verifies, so the published name alone gives a usable check. A relative ``path`` is relative to the working
directory the command runs in (the configs in ``configs/_base_/models/`` expect a ``weights/`` folder there).
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

import torch
from pydantic import field_validator
from torch import Tensor, nn

from amateur_drawings.config import StrictModel
from amateur_drawings.errors import AmateurDrawingsError

_HEX = re.compile(r"^[0-9a-f]{8,64}$")


class WeightsError(AmateurDrawingsError):
    """A weights file is missing, fails its checksum, is not a state dict or does not fit the model."""


class WeightsFile(StrictModel):
    """A local state-dict file (torchvision format) and, optionally, its SHA-256 (full or a >= 8 hex-digit prefix)."""

    path: Path
    sha256: str | None = None

    @field_validator("sha256")
    @classmethod
    def _check_sha256(cls, value: str | None) -> str | None:
        if value is None:
            return None
        value = value.strip().lower()
        if not _HEX.match(value):
            raise ValueError(f"sha256 must be 8 to 64 hex digits (a prefix is allowed), got {value!r}")
        return value


def file_sha256(path: str | Path, chunk_bytes: int = 1 << 20) -> str:
    """The SHA-256 hex digest of a file, read in chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(chunk_bytes):
            digest.update(chunk)
    return digest.hexdigest()


def _torch_load(path: Path, what: str, kind: str):
    """``torch.load(path, weights_only=True)`` on CPU; any failure is one :class:`WeightsError` line."""
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # pickle.UnpicklingError for foreign objects; zip and runtime errors for junk
        first_line = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise WeightsError(f"{what}: {path}: cannot be read as {kind} (it is loaded with weights_only=True, so "
                           f"files holding other Python objects are refused): {first_line}") from error


def load_torch_file(path: str | Path, *, what: str, required: Iterable[str] = ()) -> dict:
    """The dict saved in ``path`` by ``torch.save``, read with ``weights_only=True``: no pickled code runs.

    This is the one reader of checkpoints a user can hand over or that sit in a work folder (training state,
    embedding models). Tensors, numbers, strings and plain containers load; a pickle that names any other Python
    object (a ``__reduce__`` payload, a pickled class) is refused with a :class:`WeightsError` naming the file, as
    is a file that is not a dict or lacks one of the ``required`` keys (``what`` starts the message).
    """
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"{what}: {path} not found")
    loaded = _torch_load(path, what, "a checkpoint of this toolkit")
    if not isinstance(loaded, dict):
        raise WeightsError(f"{what}: {path}: expected a dict, got {type(loaded).__name__}")
    missing = [key for key in required if key not in loaded]
    if missing:
        present = ", ".join(repr(key) for key in sorted(map(str, loaded)))
        raise WeightsError(f"{what}: {path}: missing key(s) {', '.join(map(repr, missing))} (has {present})")
    return loaded


def load_state_dict(ref: WeightsFile, *, what: str) -> dict[str, Tensor]:
    """The tensors of ``ref`` (on CPU), after checking that the file exists and matches its checksum.

    ``what`` says what the weights are for (``"detector COCO weights"``); it starts every error message. The file
    is read with ``weights_only=True`` (no pickled code runs). A mapping of names to tensors is accepted, and so is
    one of this toolkit's checkpoints (its ``model_state``).
    """
    path = Path(ref.path)
    if not path.is_file():
        raise WeightsError(
            f"{what}: weights file {path} not found (nothing is downloaded; put the file there or fix the path)"
        )
    if ref.sha256 is not None:
        actual = file_sha256(path)
        if not actual.startswith(ref.sha256):
            raise WeightsError(f"{what}: {path}: checksum mismatch: expected sha256 {ref.sha256}, actual {actual}")
    loaded = _torch_load(path, what, "a torch state dict")
    if isinstance(loaded, Mapping) and isinstance(loaded.get("model_state"), Mapping):
        loaded = loaded["model_state"]
    if not isinstance(loaded, Mapping) or not loaded:
        raise WeightsError(f"{what}: {path}: not a state dict (got {type(loaded).__name__})")
    not_tensors = [
        str(key) for key, value in loaded.items() if not (isinstance(key, str) and isinstance(value, Tensor))
    ]
    if not_tensors:
        raise WeightsError(
            f"{what}: {path}: not a state dict: {len(not_tensors)} entries are not name -> tensor, e.g. "
            f"{', '.join(not_tensors[:5])}"
        )
    return dict(loaded)


def _matches(key: str, patterns: Iterable[str]) -> bool:
    return any(key == p or (p.endswith(".") and key.startswith(p)) or re.fullmatch(p, key) for p in patterns)


def apply_state_dict(
    module: nn.Module,
    state: Mapping[str, Tensor],
    *,
    what: str,
    allow_missing: Iterable[str] = (),
    allow_unexpected: Iterable[str] = (),
) -> None:
    """Load ``state`` into ``module``; any missing, unexpected or shape-mismatched key is one :class:`WeightsError`.

    ``allow_missing`` / ``allow_unexpected`` are key names, prefixes ending in ``.`` or regular expressions
    (``"fc."`` allows an ImageNet classifier the trunk has no use for). ``num_batches_tracked`` buffers are never
    required: :class:`torchvision.ops.FrozenBatchNorm2d` has none.
    """
    allow_missing, allow_unexpected = tuple(allow_missing), tuple(allow_unexpected)
    own = module.state_dict()
    missing = [
        k for k in own if k not in state and not k.endswith("num_batches_tracked") and not _matches(k, allow_missing)
    ]
    unexpected = [
        k for k in state if k not in own and not k.endswith("num_batches_tracked") and not _matches(k, allow_unexpected)
    ]
    mismatched = [
        f"{k} (file {tuple(state[k].shape)}, model {tuple(own[k].shape)})"
        for k in state
        if k in own and tuple(state[k].shape) != tuple(own[k].shape)
    ]
    problems = []
    for label, keys in (("missing", missing), ("unexpected", unexpected), ("shape-mismatched", mismatched)):
        if keys:
            shown = ", ".join(keys[:10]) + (f", ... (+{len(keys) - 10} more)" if len(keys) > 10 else "")
            problems.append(f"{len(keys)} {label} keys: {shown}")
    if problems:
        raise WeightsError(f"{what}: weights do not fit the model: " + "; ".join(problems))
    usable = {k: v for k, v in state.items() if k in own}
    module.load_state_dict(usable, strict=False)
