"""The one owner of a curation run's work directory (:class:`Paths`) and the reader of its stage outputs.

- ``config.resolved.yaml``;
- ``embed/train/``: the one trainer's run directory (``latest.pth``, ``metrics.jsonl``, ``best.pth``...) and
  ``embedding_model.pt``; ``embed/features/`` (shards + ``manifest.json``);
- ``signals/``: per-image hashes, ORB key points and statistics (:mod:`filtering.signals`);
- ``cluster/``: arrays, ``clustering.json``, ``gallery.html``, ``decisions.jsonl``, ``retained.json``;
- ``image_review/``: ``scores.npy`` (in-domain score per row, :mod:`filtering.ood`), ``images.html``,
  ``page.json``, ``decisions.jsonl``, ``retained.json`` (cluster decisions with the per-image ones on top);
- ``dedup/``: ``pairs.npy``, ``groups.json``, ``histogram.png``, ``groups.png``, ``retained.json`` (the
  threshold used, its rule and calibration, and what the configured threshold would have removed);
- ``review/``: ``batch_NNN.html``, ``review.json``, ``decisions.jsonl``, ``final.json``, ``exclusions.json``;
- ``report.json`` and ``report.md``.

Every ``retained.json`` / ``final.json`` is a manifest: the embedding rows kept and their files and boxes.
"""

from __future__ import annotations

from pathlib import Path

from amateur_drawings.errors import ConfigError
from amateur_drawings.util.fileio import read_json_file


class Paths:
    """The folders of a run's stages under ``work_dir`` (the layout above)."""

    def __init__(self, work_dir: str | Path):
        root = Path(work_dir)
        self.root = root
        self.train = root / "embed" / "train"
        self.features = root / "embed" / "features"
        self.features_whole = root / "embed" / "features_whole"
        self.cluster = root / "cluster"
        self.signals = root / "signals"
        self.image_review = root / "image_review"
        self.dedup = root / "dedup"
        self.review = root / "review"


def read_json(path: Path, what: str) -> dict:
    if not path.exists():
        raise ConfigError(f"{path}: no {what} yet; run the earlier stage first")
    return read_json_file(path, what, ConfigError)
