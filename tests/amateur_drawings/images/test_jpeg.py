"""The one JPEG encoder (images/jpeg.py): RGB in, JPEG bytes out, the round trip close to the input and worse at a
lower quality; channels are not swapped on the way (OpenCV itself works in BGR)."""

import cv2
import numpy as np

from amateur_drawings.images.jpeg import encode_jpeg, jpeg_round_trip


def test_rgb_goes_in_and_comes_back_as_rgb():
    rng = np.random.default_rng(0)
    image = np.zeros((48, 64, 3), np.uint8)
    image[..., 0] = 220  # red
    image[:, 32:] = (30, 60, 200)  # blue right half
    image = np.clip(image + rng.integers(-8, 8, image.shape), 0, 255).astype(np.uint8)
    data = encode_jpeg(image, 90)
    assert data[:2] == b"\xff\xd8" and data[-2:] == b"\xff\xd9"
    assert np.array_equal(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)[..., ::-1],
                          jpeg_round_trip(image, 90))
    back = jpeg_round_trip(image[:, ::-1], 90)  # a non-contiguous view goes in
    assert back.flags.c_contiguous and back.dtype == np.uint8 and back.shape == image.shape
    assert np.abs(back.astype(int) - image[:, ::-1]).mean() < 6
    assert back[5, -5, 0] > 180 and back[5, 5, 2] > 150  # red on the (now) right, blue on the left
    error = {q: np.abs(jpeg_round_trip(image, q).astype(int) - image).mean() for q in (20, 95)}
    assert error[20] > error[95]
