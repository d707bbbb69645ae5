"""JPEG in memory (OpenCV): an RGB uint8 image as JPEG bytes, and the same image after a JPEG round trip (what a
camera, an upload or a re-save does to its pixels). The one encoder of the generator, the upload stream and its
re-uploads, and the review page's thumbnails."""

from __future__ import annotations

import cv2
import numpy as np


def encode_jpeg(rgb: np.ndarray, quality: int = 92) -> bytes:
    """``rgb`` (``(H, W, 3)`` uint8, RGB) as JPEG bytes at ``quality`` (0-100)."""
    ok, encoded = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise OSError(f"OpenCV could not encode a {rgb.shape[1]}x{rgb.shape[0]} JPEG")
    return encoded.tobytes()


def jpeg_round_trip(rgb: np.ndarray, quality: int) -> np.ndarray:
    """``rgb`` as it comes back from a JPEG at ``quality``: a new contiguous RGB uint8 array."""
    decoded = cv2.imdecode(np.frombuffer(encode_jpeg(rgb, quality), np.uint8), cv2.IMREAD_COLOR)
    return np.ascontiguousarray(decoded[..., ::-1])
