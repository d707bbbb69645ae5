"""Writes ``docs/skirt.png``: char2 (a shipped real drawing) in the built-in ``dab`` at frames 240, 260, 281 and 300,
rigged without (top) and with (bottom) the skirt following the pelvis (``rig_character(..., skirt=False/True)``).

    python docs/skirt_figure.py
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from amateur_drawings.animate.animation import animate, load_motion, rig_character
from amateur_drawings.animate.character import load_character
from amateur_drawings.sample_data import sample_characters

OUT = Path(__file__).with_name("skirt.png")
FRAMES = (240, 260, 281, 300)


def main() -> None:
    character = load_character(sample_characters()["char2"])
    motion = load_motion("dab")
    rows = []
    for skirt in (False, True):
        clip = animate(rig_character(character, skirt=skirt), motion, fps=1.0 / motion.bvh.frame_time_s,
                       max_frames=max(FRAMES) + 1, camera="fixed")
        tiles = []
        for frame in FRAMES:
            rgba = clip.frames[frame].astype(np.float32)
            alpha = rgba[..., 3:4] / 255.0
            tile = np.round(rgba[..., :3] * alpha + 255.0 * (1.0 - alpha)).astype(np.uint8)
            cv2.putText(tile, f"frame {frame}, skirt {'follows the pelvis' if skirt else 'as before'}", (6, 18),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
            tiles.append(tile)
        rows.append(np.concatenate(tiles, axis=1))
    image = np.concatenate(rows, axis=0)
    scale = 1000 / image.shape[1]
    image = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    Image.fromarray(image).quantize(colors=128, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(
        OUT, optimize=True)
    print(f"wrote {OUT} ({image.shape[1]}x{image.shape[0]}, {OUT.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
