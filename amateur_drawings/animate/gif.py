"""GIF files encoded in this process: the file's blocks around the C LZW of :mod:`amateur_drawings.animate.native`.

A GIF89a with one global palette (the clip's :class:`~amateur_drawings.animate.render.GifPalette`, 256 entries,
index 255 transparent), looping forever (the NETSCAPE2.0 extension), and per frame a graphic control extension
(its delay, disposal "restore to background", transparency) and one image: the frame's opaque pixels' box, its
palette indices LZW-encoded by ``_native.gif_frame``, which releases the GIL, so a feeding thread encodes one frame
while the rendering thread draws the next, and a finished clip is encoded by two threads where a core is idle.
Decoded, every frame is exactly its :meth:`GifPalette.indices` (``test_animate_native.py``, with Pillow's and
ffmpeg's decoders), as ffmpeg's GIFs of the same indices are.
"""

from __future__ import annotations

import os
import struct
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.native import native
from amateur_drawings.fileio import atomic_path

#: The palette index that is transparency (GifPalette's; a GIF names it in each frame's control extension).
TRANSPARENT = 255


def gif_header(size_wh: tuple[int, int], colours: np.ndarray) -> bytes:
    """Signature, logical screen (global table of 256 colours, background = the transparent index), the palette
    (``colours``, ``(n <= 255, 3)`` uint8, then black) and the loop-forever extension."""
    width, height = size_wh
    table = np.zeros((256, 3), np.uint8)
    table[: len(colours)] = colours
    screen = struct.pack("<6sHHBBB", b"GIF89a", width, height, 0xF7, TRANSPARENT, 0)
    return screen + table.tobytes() + b"\x21\xff\x0bNETSCAPE2.0\x03\x01\x00\x00\x00"


def gif_image(box: tuple[int, int, int, int], data: bytes, delay_cs: int) -> bytes:
    """One frame: its control extension (``delay_cs``, disposal 2: the box is cleared before the next frame, so
    nothing of one frame shows in the next; index 255 transparent) and its image (``box`` = x, y, w, h, and
    ``data``, the LZW data of ``_native.gif_frame``)."""
    return struct.pack("<BBBBHBB", 0x21, 0xF9, 4, 0x09, delay_cs, TRANSPARENT, 0) + struct.pack("<BHHHHB", 0x2C, *box,
                                                                                                0) + data


def _encoder(path: str | os.PathLike, size_wh: tuple[int, int], lookup: np.ndarray, delay_cs: int):
    width, height = size_wh

    def encode(numbered: tuple[int, np.ndarray]) -> bytes:
        number, frame = numbered
        if frame.shape != (height, width, 4) or frame.dtype != np.uint8:
            raise AnimationError(f"{path}: frame {number} is {frame.shape[1]}x{frame.shape[0]}"
                                 f"{'' if frame.ndim == 3 and frame.shape[2] == 4 else ' (not RGBA)'}, the clip "
                                 f"{width}x{height}")
        x, y, w, h, data = native.gif_frame(np.ascontiguousarray(frame), width, height, lookup)
        return gif_image((x, y, w, h), data, delay_cs)

    return encode


def _write_file(out, size_wh: tuple[int, int], palette, images: Iterable[bytes]) -> None:
    """A whole GIF into the open binary file ``out``: header, the encoded frames, trailer."""
    out.write(gif_header(size_wh, palette.colours))
    out.writelines(images)
    out.write(b";")


def gif_consumer(path: str | os.PathLike, tmp: Path, size_wh: tuple[int, int], delay_cs: int, palette):
    """A :class:`~amateur_drawings.animate.render.FrameSink` consumer: ``consume(frames)`` writes ``tmp`` as the
    GIF of the frames, each encoded as it arrives."""
    encode = _encoder(path, size_wh, palette.lookup, delay_cs)

    def consume(frames: Iterable[np.ndarray]) -> None:
        with open(tmp, "wb") as out:
            _write_file(out, size_wh, palette, map(encode, enumerate(frames)))

    return consume


def decode_gif(path: str | os.PathLike) -> list[np.ndarray]:
    """Every frame of a GIF as shown, ``(H, W, 4)`` RGBA (Pillow's decoder: disposal and transparency applied)."""
    from PIL import Image

    with Image.open(path) as image:
        frames = []
        for index in range(image.n_frames):
            image.seek(index)
            frames.append(np.array(image.convert("RGBA")))
    return frames


def write_native_gif(path: str | os.PathLike, frames: Sequence[np.ndarray], delay_cs: int, palette,
                     threads: int = 1) -> Path:
    """The GIF of finished ``frames`` (``(H, W, 4)`` RGBA), written atomically, encoded by ``threads`` threads
    (frames in order: each thread's next frame is the next unencoded one)."""
    if native is None:
        raise AnimationError(f"{path}: the animation's C extension is not built (see native.py)")
    height, width = frames[0].shape[:2]
    encode = _encoder(path, (width, height), palette.lookup, delay_cs)
    with atomic_path(path, suffix=".gif") as tmp, open(tmp, "wb") as out:
        if threads > 1:
            with ThreadPoolExecutor(threads) as pool:
                _write_file(out, (width, height), palette, pool.map(encode, enumerate(frames)))
        else:
            _write_file(out, (width, height), palette, map(encode, enumerate(frames)))
    return Path(path)
