"""Frames piped to an ffmpeg process (the one ``imageio-ffmpeg`` ships): MP4's encoder, and the GIF encoder where
the C extension is not built."""

from __future__ import annotations

import os
from fractions import Fraction
from pathlib import Path
from typing import Iterable

import numpy as np

from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.output.sink import FrameSink


def start_writer(path: str | os.PathLike, tmp: Path, size_wh: tuple[int, int], fps: float | Fraction,
                 pix_fmt_in: str, codec: str, pix_fmt_out: str, output_params: list[str]):
    """A started ``imageio-ffmpeg`` writer of ``tmp`` (its process runs; start writers from one thread: the
    process is forked with a pre-exec hook, which is not safe from several threads at once)."""
    import imageio_ffmpeg

    width, height = size_wh
    writer = imageio_ffmpeg.write_frames(
        str(tmp), (width, height), fps=fps, codec=codec, pix_fmt_in=pix_fmt_in, pix_fmt_out=pix_fmt_out,
        macro_block_size=1 if codec == "gif" else 2, ffmpeg_log_level="error", quality=None if codec == "gif" else 5,
        output_params=output_params,
    )
    try:
        writer.send(None)
    except (OSError, RuntimeError) as error:
        writer.close()
        raise _ffmpeg_error(path, codec, error) from None
    return writer


def feed_writer(path: str | os.PathLike, writer, frames: Iterable[np.ndarray], size_wh: tuple[int, int],
                codec: str, encode) -> None:
    """Send every frame's buffers to a started writer and wait for ffmpeg to finish the file."""
    width, height = size_wh
    try:
        for number, frame in enumerate(frames):
            if frame.shape[:2] != (height, width):
                raise AnimationError(f"{path}: frame {number} is {frame.shape[1]}x{frame.shape[0]}, the clip "
                                     f"{width}x{height}")
            for buffer in encode(frame):
                writer.send(buffer)
        writer.close()
    except (OSError, RuntimeError) as error:
        raise _ffmpeg_error(path, codec, error) from None
    finally:
        writer.close()


def _ffmpeg_error(path: str | os.PathLike, codec: str, error: Exception) -> AnimationError:
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    detail = lines[0] + (f" ({lines[-1]})" if len(lines) > 1 else "") if lines else type(error).__name__
    return AnimationError(f"{path}: ffmpeg could not write the {codec} file: {detail}")


def ffmpeg_sink(path: str | os.PathLike, size_wh: tuple[int, int], fps: float | Fraction, pix_fmt_in: str,
                codec: str, pix_fmt_out: str, output_params: list[str], encode, suffix: str) -> FrameSink:
    """A :class:`FrameSink` piping ``encode(frame)``'s buffers to an ffmpeg process."""
    def start(tmp: Path):
        writer = start_writer(path, tmp, size_wh, fps, pix_fmt_in, codec, pix_fmt_out, output_params)
        return lambda frames: feed_writer(path, writer, frames, size_wh, codec, encode)

    return FrameSink(path, suffix, start)

