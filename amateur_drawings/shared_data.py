"""Where the team's shared data is (the paper, real characters, motion clips): ``../shared`` beside a checkout."""

from __future__ import annotations

import os
from pathlib import Path

TOOLKIT_DIR = Path(__file__).resolve().parents[1]


def find_shared_dir() -> Path | None:
    """$AMATEUR_DRAWINGS_SHARED, else ``shared/`` beside the working directory or the toolkit's folder (``../shared``),
    else inside the toolkit's folder; the first that holds ``characters/``. None when there is none."""
    candidates = [Path(p) for p in [os.environ.get("AMATEUR_DRAWINGS_SHARED")] if p]
    candidates += [Path.cwd().parent / "shared", TOOLKIT_DIR.parent / "shared", TOOLKIT_DIR / "shared"]
    return next((c for c in candidates if (c / "characters").is_dir()), None)
