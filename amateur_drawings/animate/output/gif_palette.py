"""A clip's GIF palette (one for the whole clip: a character's colours do not change) and the table that
quantises an RGBA frame by one lookup."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np
from PIL import Image


@dataclass(frozen=True, eq=False)
class GifPalette:
    """A clip's GIF palette and the table that quantises a frame by one lookup.

    ``colours``: ``(n, 3)`` uint8, indices 0..n-1; index 255 is transparency. ``lookup``: ``(65536,)`` uint8
    palette index per 16-bit key ``opaque << 15 | r5 << 10 | g5 << 5 | b5`` (the nearest colour to each 5-5-5 RGB
    cell's centre; 255 for every key whose alpha is under 128)."""

    colours: np.ndarray
    lookup: np.ndarray

    @property
    def ffmpeg_palette(self) -> bytes:
        """The 256-entry palette as ffmpeg's ``pal8`` frames carry it: native-endian uint32 ARGB. Only index 255 is
        transparent (ffmpeg takes the first entry with zero alpha as the GIF's transparent index), unused ones are
        opaque black."""
        argb = np.full(256, 0xFF000000, np.uint32)
        rgb = self.colours.astype(np.uint32)
        argb[: len(rgb)] |= rgb[:, 0] << 16 | rgb[:, 1] << 8 | rgb[:, 2]
        argb[255] = 0
        return argb.tobytes()

    def indices(self, frame: np.ndarray) -> np.ndarray:
        """``(H, W)`` uint8 palette indices of an ``(H, W, 4)`` RGBA frame (255 where alpha < 128)."""
        out = np.full(frame.shape[:2], 255, dtype=np.uint8)
        frame = np.ascontiguousarray(frame)
        x, y, w, h = cv2.boundingRect(cv2.extractChannel(frame, 3))  # the figure's box: the rest is clear
        if w and h:
            # Each channel's part of the key in one LUT (uint16 lanes with disjoint bits), summed across the four
            # lanes of each pixel by one multiply of the pixel's 64 bits: the top 16 bits are the lanes' sum.
            keys = cv2.LUT(frame[y:y + h, x:x + w], _KEY_LUT).view(np.uint64)[..., 0]
            keys *= np.uint64(0x0001000100010001)
            keys >>= np.uint64(48)
            out[y:y + h, x:x + w] = self.lookup.take(keys.view(np.int64))
        return out


#: Colours of a clip's palette by default: with the k-means steps, 32 colours quantise the shipped drawings about as
#: closely as 64 median-cut colours did, in a GIF 11-21% smaller (``bench/bench_gif_size.py``).
DEFAULT_COLOURS = 32

#: Per channel (R, G, B, A) of an 8-bit value, its lane of the 16-bit GIF key (see :class:`GifPalette`).
_KEY_LUT = np.stack([(np.arange(256, dtype=np.uint16) >> 3) << 10, (np.arange(256, dtype=np.uint16) >> 3) << 5,
                     np.arange(256, dtype=np.uint16) >> 3,
                     (np.arange(256) >= 128).astype(np.uint16) << 15], axis=-1)[None]


def gif_palette_samples(frames: int, samples: int = 8) -> list[int]:
    """The frame numbers :func:`gif_palette` reads (``samples`` spread evenly over a clip of ``frames``): render
    these first to know a streamed GIF's palette before its first frame."""
    return [int(i) for i in np.linspace(0, frames - 1, min(samples, frames)).astype(int)]


def gif_palette(frames: Sequence[np.ndarray], colours: int = DEFAULT_COLOURS, samples: int = 8,
                max_pixels: int = 1 << 16, refine_steps: int = 6) -> GifPalette:
    """One palette for the whole clip (a character's colours do not change): median cut of the opaque pixels of
    ``samples`` frames spread over the clip (every k-th pixel, at most ``max_pixels``), refined by up to
    ``refine_steps`` k-means (Lloyd) steps on a quarter of them, and each 5-5-5 RGB cell's nearest palette colour.

    Median cut alone splits boxes by population, so the paper's grain gets many near-white colours and a
    drawing's few saturated ones too few; the k-means steps move the colours to the means of the pixels they
    take, which lowers the quantisation error at the same number of colours (``bench/bench_gif_size.py``)."""
    picked = [frames[i] for i in gif_palette_samples(len(frames), samples)]
    opaque = np.concatenate([f[..., :3][f[..., 3] >= 128] for f in picked])
    if len(opaque) == 0:
        opaque = np.zeros((1, 3), np.uint8)
    opaque = opaque[:: max(1, -(-len(opaque) // max_pixels))]
    strip = Image.fromarray(np.ascontiguousarray(opaque[None, :, :]))
    quantized = strip.quantize(colors=colours, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    palette = np.array(quantized.getpalette()[: colours * 3], dtype=np.uint8).reshape(-1, 3)
    # Lloyd steps on a quarter of those pixels at most: as close a palette, in a quarter of the time.
    fewer = opaque[:: max(1, -(-len(opaque) // (max_pixels // 4)))]
    palette = _refined(palette, fewer.astype(np.float32), refine_steps)
    cells = (np.stack(np.meshgrid(np.arange(32), np.arange(32), np.arange(32), indexing="ij"), -1).reshape(-1, 3)
             * 8 + 4).astype(np.float32)
    lookup = np.full(1 << 16, 255, dtype=np.uint8)
    lookup[1 << 15:] = _nearest(palette.astype(np.float32), cells)
    return GifPalette(colours=palette, lookup=lookup)


def _nearest(palette: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Index of the nearest ``palette`` colour (``(n, 3)`` float32) of each of ``points`` (``(m, 3)`` float32):
    |c - p|^2 = |c|^2 - 2 c.p + |p|^2, and |c|^2 is the same for every p."""
    return np.argmin((palette * palette).sum(axis=1) - 2.0 * points @ palette.T, axis=1).astype(np.uint8)


def _refined(palette: np.ndarray, pixels: np.ndarray, steps: int) -> np.ndarray:
    """``palette`` (``(n, 3)`` uint8) after up to ``steps`` Lloyd steps on ``pixels``: each colour moves to the
    mean of the pixels nearest to it (a colour no pixel picks stays); stops early once no colour moves."""
    centres = palette.astype(np.float64)
    for _ in range(steps):
        nearest = _nearest(centres.astype(np.float32), pixels)
        counts = np.bincount(nearest, minlength=len(centres))
        sums = np.stack([np.bincount(nearest, weights=pixels[:, c], minlength=len(centres)) for c in range(3)], 1)
        moved = np.where(counts[:, None] > 0, sums / np.maximum(counts, 1)[:, None], centres)
        if np.abs(moved - centres).max() < 0.5:
            centres = moved
            break
        centres = moved
    return np.clip(np.round(centres), 0, 255).astype(np.uint8)
