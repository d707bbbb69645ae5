"""A character folder given the reference tool's ``image.png`` and ``bounding_box.yaml``: the texture pasted into a
larger light sheet at a known place (the shipped characters have only ``texture.png``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from PIL import Image

from amateur_drawings.animate.character import load_character


def add_photo(folder: Path, left: int = 70, top: int = 100) -> tuple[int, int]:
    """Write ``folder/image.png`` (the texture at ``left, top`` on a sheet 200 px wider and 150 px taller) and its
    ``bounding_box.yaml``; returns the texture's ``(width, height)``."""
    character = load_character(folder)
    height, width = character.mask.shape
    photo = np.full((height + 150, width + 200, 3), 250, np.uint8)
    photo[top:top + height, left:left + width] = character.texture[..., :3]
    Image.fromarray(photo).save(folder / "image.png")
    (folder / "bounding_box.yaml").write_text(yaml.safe_dump({"left": left, "top": top, "right": left + width,
                                                               "bottom": top + height}))
    return width, height
