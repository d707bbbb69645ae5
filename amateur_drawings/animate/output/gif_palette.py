"""A clip's GIF palette (one for the whole clip: a character's colours do not change) and the table that
quantises an RGBA frame by one lookup."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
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
    cell's centre; 255 for every key whose alpha is under 128). ``near``: the lossy LZW's table
    (:func:`near_table`, for ``tolerance``), or None: exact."""

    colours: np.ndarray
    lookup: np.ndarray
    near: np.ndarray | None = None
    tolerance: float = 0.0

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

    def close(self) -> np.ndarray:
        """``(256, 256)`` bool: which palette indices count as the same colour in a frame difference (an index and
        itself; with a ``tolerance``, colours within it, Euclidean RGB; the transparent index only itself)."""
        close = np.eye(256, dtype=bool)
        if self.tolerance > 0:
            rgb = self.colours.astype(np.float64)
            count = len(rgb)
            close[:count, :count] = np.sqrt(((rgb[:, None] - rgb[None]) ** 2).sum(axis=-1)) <= self.tolerance
        return close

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


#: Colours of a clip's palette when it is not chosen for the clip (:func:`clip_colours`): with the k-means steps, 32
#: colours quantise the shipped drawings about as closely as 64 median-cut colours did.
DEFAULT_COLOURS = 32
#: The palette sizes :func:`clip_colours` tries, and the quantisation error (mean squared, per opaque pixel) a
#: doubling of the colours must remove per extra bit per opaque pixel of LZW data to be taken.
COLOUR_LADDER = (16, 32, 64)
MSE_PER_BIT = 60.0

#: Per channel (R, G, B, A) of an 8-bit value, its lane of the 16-bit GIF key (see :class:`GifPalette`).
_KEY_LUT = np.stack([(np.arange(256, dtype=np.uint16) >> 3) << 10, (np.arange(256, dtype=np.uint16) >> 3) << 5,
                     np.arange(256, dtype=np.uint16) >> 3,
                     (np.arange(256) >= 128).astype(np.uint16) << 15], axis=-1)[None]


#: Lossy LZW by default: a string may take a pixel whose own palette colour is within this RGB distance of the
#: colour the string gives it (``bench/bench_gif_size.py`` measured the size against PSNR and SSIM).
DEFAULT_TOLERANCE = 7.0
#: Candidates per index in :func:`near_table` (``_native_gif.c``'s NEAR_CANDIDATES).
NEAR_CANDIDATES = 8


def near_table(colours: np.ndarray, tolerance: float) -> np.ndarray | None:
    """The lossy LZW's table (``_native.gif_frame``'s ``near``): ``(256, NEAR_CANDIDATES)`` uint8, row ``i`` the
    other palette indices whose colours lie within ``tolerance`` (Euclidean RGB) of colour ``i``, nearest first,
    255 after the last; None when ``tolerance`` is 0 (exact)."""
    if tolerance <= 0:
        return None
    table = np.full((256, NEAR_CANDIDATES), 255, np.uint8)
    rgb = colours.astype(np.float64)
    distance = np.sqrt(((rgb[:, None] - rgb[None]) ** 2).sum(axis=-1))
    for index in range(len(rgb)):
        order = np.argsort(distance[index], kind="stable")
        picked = [j for j in order if j != index and distance[index, j] <= tolerance][:NEAR_CANDIDATES]
        table[index, :len(picked)] = picked
    return table


def gif_palette_samples(frames: int, samples: int = 8) -> list[int]:
    """The frame numbers :func:`gif_palette` reads (``samples`` spread evenly over a clip of ``frames``): render
    these first to know a streamed GIF's palette before its first frame."""
    return [int(i) for i in np.linspace(0, frames - 1, min(samples, frames)).astype(int)]


def clip_colours(frames: Sequence[np.ndarray], opaque: np.ndarray, tolerance: float = DEFAULT_TOLERANCE,
                 max_pixels: int = 1 << 14) -> int:
    """:func:`_chosen_colours`'s number of colours."""
    return _chosen_colours(frames, opaque, tolerance, max_pixels)[0]


def _chosen_colours(frames: Sequence[np.ndarray], opaque: np.ndarray, tolerance: float = DEFAULT_TOLERANCE,
                    max_pixels: int = 1 << 14) -> tuple[int, np.ndarray | None]:
    """How many colours a clip's palette gets (``frames``: the palette's sample frames, ``opaque``: their opaque
    pixels): starting from the first size of :data:`COLOUR_LADDER`, the colours are doubled while the doubling buys
    at least :data:`MSE_PER_BIT` of quantisation error (mean squared, per opaque pixel) per extra bit per opaque
    pixel of the sample frames' LZW data (encoded as the GIF will be, lossy included). A rate-distortion rule: a
    drawing in a few inks on grainy paper (char1) stays at 16, since more colours go on the grain, which costs
    LZW far more than it removes; a crayon drawing (char3) goes to 64 (``bench/bench_gif_size.py``). Also returns
    the chosen size's median cut of every k-th opaque pixel (at most ``max_pixels``; None where the size was not
    chosen by trial), which :func:`gif_palette` refines."""
    from amateur_drawings.animate.native import native

    if native is None or len(opaque) < 2:
        return DEFAULT_COLOURS, None
    fewer = opaque[:: max(1, -(-len(opaque) // max_pixels))]
    pixels = fewer.astype(np.float32)

    contiguous = [np.ascontiguousarray(f) for f in frames]

    def encoded_bytes(frame: np.ndarray, lookup: np.ndarray, near: np.ndarray | None) -> int:
        return len(native.gif_frame(frame, frame.shape[1], frame.shape[0], lookup, near)[4])

    cuts: dict[int, np.ndarray] = {}

    def cost(count: int) -> tuple[float, float]:
        cuts[count] = _median_cut(fewer, count)
        palette = _refined(cuts[count], pixels, 2)
        lookup = _lookup(palette)
        near = near_table(palette, tolerance)
        # The trial encodings release the GIL: two threads, where the job's second core would otherwise wait.
        with ThreadPoolExecutor(2) as pool:
            bits = sum(pool.map(encoded_bytes, contiguous, [lookup] * len(frames), [near] * len(frames))) * 8.0
        error = pixels - palette.astype(np.float32)[_nearest(palette.astype(np.float32), pixels)]
        return bits / len(opaque), float((error ** 2).sum(axis=1).mean())

    chosen, (bits, error) = COLOUR_LADDER[0], cost(COLOUR_LADDER[0])
    for count in COLOUR_LADDER[1:]:
        more_bits, less_error = cost(count)
        if more_bits <= bits or (error - less_error) / (more_bits - bits) < MSE_PER_BIT:
            break
        chosen, bits, error = count, more_bits, less_error
    return chosen, cuts[chosen]


def _median_cut(pixels: np.ndarray, colours: int) -> np.ndarray:
    """Pillow's median cut of ``(N, 3)`` uint8 pixels into at most ``colours`` colours (``(n, 3)`` uint8)."""
    strip = Image.fromarray(np.ascontiguousarray(pixels[None, :, :]))
    quantized = strip.quantize(colors=colours, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    return np.array(quantized.getpalette()[: colours * 3], dtype=np.uint8).reshape(-1, 3)


def gif_palette(frames: Sequence[np.ndarray], colours: int | None = None, samples: int = 8,
                max_pixels: int = 1 << 14, refine_steps: int = 6, tolerance: float = DEFAULT_TOLERANCE) -> GifPalette:
    """One palette for the whole clip (a character's colours do not change): median cut of the opaque pixels of
    ``samples`` frames spread over the clip (every k-th pixel, at most ``max_pixels``: Pillow's median cut takes
    super-linear time, 4 times the pixels about 7 times as long), refined by up to ``refine_steps`` k-means (Lloyd)
    steps on the same pixels, and each 5-5-5 RGB cell's nearest palette colour.

    Median cut alone splits boxes by population, so the paper's grain gets many near-white colours and a
    drawing's few saturated ones too few; the k-means steps move the colours to the means of the pixels they
    take, which lowers the quantisation error at the same number of colours (``bench/bench_gif_size.py``).
    ``colours``: at most 255; None: :func:`clip_colours` of those pixels. ``tolerance``: the lossy LZW's
    (:func:`near_table`; 0: exact)."""
    picked = [frames[i] for i in gif_palette_samples(len(frames), samples)]
    opaque = np.concatenate([opaque_rgb(f) for f in picked])
    if len(opaque) == 0:
        opaque = np.zeros((1, 3), np.uint8)
    cut = None
    if colours is None:
        colours, cut = _chosen_colours(picked, opaque, tolerance, max_pixels)
    fewer = opaque[:: max(1, -(-len(opaque) // max_pixels))]
    palette = _refined(_median_cut(fewer, colours) if cut is None else cut, fewer.astype(np.float32), refine_steps)
    return GifPalette(colours=palette, lookup=_lookup(palette), near=near_table(palette, tolerance), tolerance=float(tolerance))


def opaque_rgb(frame: np.ndarray) -> np.ndarray:
    """``(N, 3)`` uint8: the RGB of an ``(H, W, 4)`` RGBA frame's opaque pixels (alpha >= 128), in row order; the
    pixels picked as whole 32-bit words (a boolean index of the frame's RGB view takes several times longer)."""
    frame = np.ascontiguousarray(frame)
    words = frame.view(np.uint32).reshape(-1)
    picked = words[frame[..., 3].reshape(-1) >= 128]
    return picked.view(np.uint8).reshape(-1, 4)[:, :3]


#: The centre of each 5-5-5 RGB cell, in key order (r5 << 10 | g5 << 5 | b5).
_CELLS = (np.stack(np.meshgrid(np.arange(32), np.arange(32), np.arange(32), indexing="ij"), -1).reshape(-1, 3)
          * 8 + 4).astype(np.float32)


def _lookup(palette: np.ndarray) -> np.ndarray:
    """:attr:`GifPalette.lookup` of ``palette``: each 5-5-5 cell's nearest colour, 255 for the transparent keys."""
    lookup = np.full(1 << 16, 255, dtype=np.uint8)
    lookup[1 << 15:] = _nearest(palette.astype(np.float32), _CELLS)
    return lookup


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
