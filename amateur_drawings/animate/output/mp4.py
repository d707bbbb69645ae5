"""H.264 MP4 files (yuv420p, plays everywhere), RGBA frames composited over a background, encoded by ffmpeg."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.output.ffmpeg import ffmpeg_sink
from amateur_drawings.animate.output.sink import FrameSink
from amateur_drawings.animate.render import composite


def write_mp4(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: float,
              background: np.ndarray | tuple[int, int, int] = (255, 255, 255)) -> Path:
    """Write frames as H.264 MP4 (yuv420p, plays everywhere) through the ffmpeg that ``imageio-ffmpeg`` ships."""
    if len(frames) == 0:
        raise AnimationError(f"{path}: no frames to write")
    height, width = frames[0].shape[:2]
    if width % 2 or height % 2:
        raise AnimationError(f"{path}: H.264 needs even frame sides, got {width}x{height}")
    with open_mp4(path, (width, height), fps, background) as sink:
        for frame in frames:
            sink.write(frame)
    return Path(path)


def open_mp4(path: str | os.PathLike, size_wh: tuple[int, int], fps: float,
             background: np.ndarray | tuple[int, int, int] = (255, 255, 255)) -> FrameSink:
    """A :class:`FrameSink` writing H.264 MP4 (as :func:`write_mp4`), RGBA frames composited over ``background``."""
    width, height = size_wh
    if width % 2 or height % 2:
        raise AnimationError(f"{path}: H.264 needs even frame sides, got {width}x{height}")
    return ffmpeg_sink(path, size_wh, fps, "rgb24", "libx264", "yuv420p",
                       ["-movflags", "+faststart", "-preset", "veryfast"],
                       lambda frame: [np.ascontiguousarray(composite(frame, background) if frame.shape[2] == 4
                                                           else frame)], ".mp4")


