"""GIF files: :func:`write_gif` (a finished clip) and :func:`open_gif` (a streamed one).

Encoded in this process where the C extension is built: the file's blocks around the C LZW of
:mod:`amateur_drawings.animate.native`.

A GIF89a with one global palette (the clip's :class:`~amateur_drawings.animate.output.gif_palette.GifPalette`, 256 entries,
index 255 transparent), looping forever (the NETSCAPE2.0 extension), and per frame a graphic control extension
(its delay, disposal "restore to background", transparency) and one image: the frame's opaque pixels' box, its
palette indices LZW-encoded by ``_native.gif_frame``, which releases the GIL, so a feeding thread encodes one frame
while the rendering thread draws the next, and a finished clip is encoded by two threads where a core is idle.
Decoded, every frame is exactly its :meth:`GifPalette.indices` (``test_animate_native.py``, with Pillow's and
ffmpeg's decoders), as ffmpeg's GIFs of the same indices are. Without the extension, ffmpeg encodes the same indices
(:mod:`.ffmpeg`).
"""

from __future__ import annotations

import os
import struct
from concurrent.futures import ThreadPoolExecutor
from fractions import Fraction
from pathlib import Path
from typing import Iterable, NamedTuple, Sequence

import numpy as np

from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.native import native
from amateur_drawings.animate.output.ffmpeg import feed_writer, ffmpeg_sink, start_writer
from amateur_drawings.animate.output.gif_palette import GifPalette, gif_palette
from amateur_drawings.animate.output.sink import FrameSink
from amateur_drawings.util.fileio import atomic_path

#: The palette index that is transparency (GifPalette's; a GIF names it in each frame's control extension).
TRANSPARENT = 255
#: GIF delays are whole centiseconds and browsers clamp delays under 20 ms, so a GIF plays at most at 50 frames/s.
GIF_MIN_DELAY_CS = 2


def gif_header(size_wh: tuple[int, int], colours: np.ndarray) -> bytes:
    """Signature, logical screen (global table of 256 colours, background = the transparent index), the palette
    (``colours``, ``(n <= 255, 3)`` uint8, then black) and the loop-forever extension."""
    width, height = size_wh
    table = np.zeros((256, 3), np.uint8)
    table[: len(colours)] = colours
    screen = struct.pack("<6sHHBBB", b"GIF89a", width, height, 0xF7, TRANSPARENT, 0)
    return screen + table.tobytes() + b"\x21\xff\x0bNETSCAPE2.0\x03\x01\x00\x00\x00"


def gif_image(box: tuple[int, int, int, int], data: bytes, delay_cs: int, disposal: int = 2) -> bytes:
    """One frame: its control extension (``delay_cs``; disposal 2: the box is cleared before the next frame, so
    nothing of one frame shows in the next; disposal 1: it stays, for a next frame that draws only what changed;
    index 255 transparent) and its image (``box`` = x, y, w, h, and ``data``, the LZW data of ``_native.gif_frame``)."""
    return struct.pack("<BBBBHBB", 0x21, 0xF9, 4, disposal << 2 | 1, delay_cs, TRANSPARENT, 0) + struct.pack(
        "<BHHHHB", 0x2C, *box, 0) + data


class _Encoded(NamedTuple):
    """One frame as ``_native.gif_frame`` encoded it: its box and LZW data; ``delta``: only what changed since the
    frame before (the rest transparent: shown as it was); ``empty``: nothing changed."""

    box: tuple[int, int, int, int]
    data: bytes
    delta: bool = False
    empty: bool = False


class _FrameEncoder:
    """Encodes a clip's frames in order (``encoder((number, frame))``, one thread). A transparent clip's frames are
    each drawn whole: a pixel turning transparent can only be cleared by the previous frame's disposal, which clears
    its whole box, and a moving figure's outline moves everywhere. An opaque clip (a GIF over a background: frame 0
    has no transparent pixel) is encoded by frame differences: after the first, a frame holds only the rectangle of
    the pixels whose palette index changed, the unchanged ones in it transparent (kept as shown, disposal 1 before
    it), until a frame with a transparent pixel (drawn whole again). A pixel counts as unchanged while its palette
    colour stays within the palette's tolerance of the colour shown (:meth:`GifPalette.close`): the paper's grain
    flickering between neighbouring colours is not redrawn, and no pixel is ever shown farther than that from its
    own colour."""

    def __init__(self, path: str | os.PathLike, size_wh: tuple[int, int], palette):
        self.path, self.size_wh, self.palette = path, size_wh, palette
        self._opaque: bool | None = None
        self._shown: np.ndarray | None = None  # the palette indices shown after the previous frame, while opaque
        self._close = palette.close()

    def __call__(self, numbered: tuple[int, np.ndarray]) -> _Encoded:
        number, frame = numbered
        width, height = self.size_wh
        if frame.shape != (height, width, 4) or frame.dtype != np.uint8:
            raise AnimationError(f"{self.path}: frame {number} is {frame.shape[1]}x{frame.shape[0]}"
                                 f"{'' if frame.ndim == 3 and frame.shape[2] == 4 else ' (not RGBA)'}, the clip "
                                 f"{width}x{height}")
        frame = np.ascontiguousarray(frame)
        if self._opaque is None:
            self._opaque = bool(frame[..., 3].min() >= 128)
        delta = empty = False
        if self._opaque:
            indices = self.palette.indices(frame)
            self._opaque = bool((indices != TRANSPARENT).all())
            if self._opaque and self._shown is not None:
                unchanged = self._close[indices, self._shown]
                empty, delta = bool(unchanged.all()), True
                frame = frame.copy()
                frame[..., 3][unchanged] = 0  # the transparent index: shown as it was
                indices = np.where(unchanged, self._shown, indices)
            self._shown = indices if self._opaque else None
        x, y, w, h, data = native.gif_frame(frame, width, height, self.palette.lookup, self.palette.near)
        return _Encoded((x, y, w, h), data, delta, empty)

    def sequential(self, frames: Iterable[np.ndarray]) -> bool:
        """Whether ``frames`` (a finished clip) must be encoded in order, by this encoder alone (an opaque clip)."""
        first = next(iter(frames), None)
        return first is not None and bool(first[..., 3].min() >= 128)


#: Most centiseconds one GIF frame is shown for (the delay field is 16 bits).
GIF_MAX_DELAY_CS = 65535


def merged_images(encoded: Iterable[_Encoded], delay_cs: int) -> Iterable[bytes]:
    """The GIF images of encoded frames, a frame identical to the one before it (the same box and data: the same
    palette indices; or a difference frame with nothing changed) merged into it as a longer delay: a clip resampled
    above its capture rate repeats poses (a 30 frames/s capture at the GIF's 33.3 repeats every tenth), and a
    repeat is only time. A frame followed by a difference frame keeps its pixels (disposal 1), any other is cleared
    (disposal 2)."""
    held, delay = None, 0
    for image in encoded:
        repeat = image.empty or (not image.delta and held is not None and not held.delta
                                 and (image.box, image.data) == (held.box, held.data))
        if held is not None and repeat and delay + delay_cs <= GIF_MAX_DELAY_CS:
            delay += delay_cs
            continue
        if held is not None:
            yield gif_image(held.box, held.data, delay, 1 if image.delta else 2)
        held, delay = image, delay_cs
    if held is not None:
        yield gif_image(held.box, held.data, delay)


def _write_file(out, size_wh: tuple[int, int], palette, encoded, delay_cs: int) -> None:
    """A whole GIF into the open binary file ``out``: header, the encoded frames (repeats merged), trailer."""
    out.write(gif_header(size_wh, palette.colours))
    out.writelines(merged_images(encoded, delay_cs))
    out.write(b";")


def gif_consumer(path: str | os.PathLike, tmp: Path, size_wh: tuple[int, int], delay_cs: int, palette):
    """A :class:`~amateur_drawings.animate.output.sink.FrameSink` consumer: ``consume(frames)`` writes ``tmp`` as the
    GIF of the frames, each encoded as it arrives."""
    encode = _FrameEncoder(path, size_wh, palette)

    def consume(frames: Iterable[np.ndarray]) -> None:
        with open(tmp, "wb") as out:
            _write_file(out, size_wh, palette, map(encode, enumerate(frames)), delay_cs)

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
    encode = _FrameEncoder(path, (width, height), palette)
    with atomic_path(path, suffix=".gif") as tmp, open(tmp, "wb") as out:
        if threads > 1 and not encode.sequential(frames):
            with ThreadPoolExecutor(threads) as pool:
                _write_file(out, (width, height), palette, pool.map(encode, enumerate(frames)), delay_cs)
        else:
            _write_file(out, (width, height), palette, map(encode, enumerate(frames)), delay_cs)
    return Path(path)


def gif_fps(requested_fps: float) -> float:
    """The frame rate a GIF can really play: 100 / a whole number of centiseconds, at most 50."""
    delay_cs = max(GIF_MIN_DELAY_CS, int(round(100.0 / requested_fps)))
    return 100.0 / delay_cs


def write_gif(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: float, colours: int | None = None,
              palette: GifPalette | None = None, parts: int | None = None) -> Path:
    """Write RGBA frames as a looping GIF with a transparent background (alpha < 128 is transparent).

    ``fps`` must be one :func:`gif_fps` returns; resample the motion to it first, so the clip plays at its speed.
    ``colours`` (at most 255; one index is transparency; None: chosen for the clip, :func:`~amateur_drawings.
    animate.output.gif_palette.clip_colours`) sets the shared palette (:func:`gif_palette`, computed once from a few
    frames, or ``palette`` when given, with its lossy LZW tolerance). Each frame is quantised by one table lookup and
    LZW-encoded by the C extension on ``parts`` threads (:func:`write_native_gif`), or,
    without it, by the ffmpeg that ``imageio-ffmpeg`` ships (``pal8`` frames in, GIF out: the indices are kept
    exactly, and ffmpeg crops each frame to its figure), a long clip cut into ``parts`` consecutive runs of frames
    encoded by that many ffmpeg processes at once and spliced into one file (the decoded frames are the same).
    ``parts`` defaults to 2 where a second core is idle and each part has at least :data:`GIF_FRAMES_PER_PART`
    frames, else 1.
    """
    if colours is not None and not 2 <= colours <= 255:
        raise AnimationError(f"{path}: a GIF palette has 2 to 255 colours besides transparency, got {colours}")
    if len(frames) == 0:
        raise AnimationError(f"{path}: no frames to write")
    delay_cs = _gif_delay_cs(path, fps)
    palette = palette or gif_palette(frames, colours)
    height, width = frames[0].shape[:2]
    parts = _gif_parts(len(frames)) if parts is None else max(1, min(int(parts), len(frames)))
    if native is not None:
        return write_native_gif(path, frames, delay_cs, palette, threads=parts)
    bounds = np.linspace(0, len(frames), parts + 1).round().astype(int)

    def start(tmp: Path):
        return start_writer(path, tmp, (width, height), Fraction(100, delay_cs), "pal8", "gif", "pal8",
                            ["-loop", "0", "-f", "gif"])

    def feed(part: int, writer) -> None:
        feed_writer(path, writer, frames[bounds[part]:bounds[part + 1]], (width, height), "gif",
                    lambda frame: [palette.indices(frame), palette.ffmpeg_palette])

    if parts == 1:
        with open_gif(path, (width, height), fps, palette) as sink:
            for frame in frames:
                sink.write(frame)
        return Path(path)
    with atomic_path(path, suffix=".gif") as tmp:
        # ffmpeg writes every frame whole (its figure's box, disposal "restore to background": nothing of one
        # frame shows in the next), so consecutive runs of frames encoded by separate ffmpeg processes, one per
        # core, splice into one GIF: the first part's header, then every part's frames.
        pieces = [tmp.with_name(f"{tmp.name}.part{part}") for part in range(parts)]
        writers = []
        try:
            writers.extend(start(piece) for piece in pieces)  # started here, fed from one thread each
            with ThreadPoolExecutor(parts) as pool:
                list(pool.map(feed, range(parts), writers))
            with open(tmp, "wb") as out:  # one part in memory at a time, its frames as views of it
                for part, piece in enumerate(pieces):
                    header, frames_of = _gif_blocks(memoryview(piece.read_bytes()), str(path))
                    out.write(header if part == 0 else b"")
                    out.writelines(frames_of)
                out.write(b";")
        finally:
            for writer in writers:
                writer.close()
            for piece in pieces:
                piece.unlink(missing_ok=True)
    return Path(path)


#: Frames per ffmpeg process below which a GIF is not split (a process costs a few tens of milliseconds to start).
GIF_FRAMES_PER_PART = 100


def _gif_parts(frames: int) -> int:
    """How many ffmpeg processes encode a GIF of ``frames`` frames: 2 where two cores are usable and one of them is
    idle (1-minute load average at most the cores less one) and each part gets at least
    :data:`GIF_FRAMES_PER_PART` frames, else 1 (on a busy machine a second process only adds its start-up and this
    process's threads: measured by ``bench/bench_animate_speed.py``)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    try:
        idle = os.getloadavg()[0] <= cores - 1
    except OSError:
        idle = False
    return 2 if cores >= 2 and idle and frames >= 2 * GIF_FRAMES_PER_PART else 1


def _gif_blocks(data: bytes | memoryview, name: str) -> tuple[bytes | memoryview, list[bytes | memoryview]]:
    """A GIF file's header (signature, screen descriptor, global colour table and the extensions before the first
    frame that are not a frame's own: the loop count) and its frames (each frame's graphic control extension and
    image, bytes as they are)."""
    def sub_blocks_end(at: int) -> int:  # past the data sub-blocks starting at ``at`` (and their terminator)
        while True:
            if at >= len(data):
                raise AnimationError(f"{name}: ffmpeg wrote a truncated GIF")
            size = data[at]
            at += 1 + size
            if size == 0:
                return at

    if bytes(data[:6]) not in (b"GIF87a", b"GIF89a") or len(data) < 13:
        raise AnimationError(f"{name}: ffmpeg did not write a GIF")
    at = 13 + (3 << ((data[10] & 7) + 1) if data[10] & 0x80 else 0)
    header_end, frames, start = None, [], at
    while at < len(data) and data[at] != 0x3B:
        kind = data[at]
        if kind == 0x21:  # extension: introducer, label, sub-blocks
            label = data[at + 1]
            end = sub_blocks_end(at + 2)
            if label != 0xF9 and header_end is None and not frames:  # the loop count, before any frame
                at = start = end
                continue
            at = end
        elif kind == 0x2C:  # image: descriptor, optional local colour table, LZW code size, sub-blocks
            flags = data[at + 9]
            at += 10 + (3 << ((flags & 7) + 1) if flags & 0x80 else 0)
            at = sub_blocks_end(at + 1)
            if header_end is None:
                header_end = start
            frames.append(data[start:at])
            start = at
        else:
            raise AnimationError(f"{name}: ffmpeg wrote an unreadable GIF (block 0x{kind:02x} at byte {at})")
    if at >= len(data):
        raise AnimationError(f"{name}: ffmpeg wrote a truncated GIF")
    return data[:header_end if header_end is not None else at], frames


def _gif_delay_cs(path: str | os.PathLike, fps: float) -> int:
    """A GIF frame's delay in centiseconds for ``fps``, which must be one :func:`gif_fps` returns."""
    delay_cs = int(round(100.0 / fps))
    if delay_cs < GIF_MIN_DELAY_CS or abs(100.0 / delay_cs - fps) > 1e-6:
        raise AnimationError(f"{path}: a GIF cannot play at {fps} frames/s; use gif_fps() to pick a rate")
    return delay_cs


def open_gif(path: str | os.PathLike, size_wh: tuple[int, int], fps: float, palette: GifPalette) -> FrameSink:
    """A :class:`FrameSink` writing a looping, transparent GIF with ``palette`` (as :func:`write_gif` writes it;
    the palette must be known before the first frame: :func:`gif_palette` of the frames :func:`gif_palette_samples`
    picks). Encoded in this process by the C LZW where it is built (:func:`gif_consumer`), else by
    one ffmpeg process."""
    delay_cs = _gif_delay_cs(path, fps)
    if native is not None:
        return FrameSink(path, ".gif", lambda tmp: gif_consumer(path, tmp, size_wh, delay_cs, palette))
    return ffmpeg_sink(path, size_wh, Fraction(100, delay_cs), "pal8", "gif", "pal8", ["-loop", "0", "-f", "gif"],
                       lambda frame: [palette.indices(frame), palette.ffmpeg_palette], ".gif")

