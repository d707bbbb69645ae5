"""Top-down pose geometry without torch: box to crop, the crop's affine warp, Gaussian heatmaps and their decoding.

The paper (Pose Estimation) crops each figure's box to 192x256 and takes "the highest-valued pixel in each heatmap"
as the joint, trained with mmpose's SimpleBaseline defaults; this module is that pipeline's numpy half, shared by the
training dataset (:mod:`amateur_drawings.datasets.pose`) and the torch-free ONNX animation path. It imports only
numpy and OpenCV.

Coordinate convention (the one of COCO keypoints, detectron2 and ``cv2.warpAffine``): a point's x, y are pixel
*indices*, pixel ``i`` being centred on ``i``. Boxes stay COCO ``[x, y, w, h]`` edges. A heatmap of stride ``s`` has
its pixel ``j`` centred on input pixel ``(j + 0.5) * s - 0.5`` (the centre of the ``s`` input pixels it covers), so
encoding and decoding round-trip without SimpleBaseline's half-cell bias.

Affines are ``(2, 3)`` float64 matrices mapping image points to crop points: ``crop = A @ [x, y, 1]``.
"""

from __future__ import annotations

import cv2
import numpy as np

#: ImageNet statistics of RGB values scaled to [0, 1]; ``normalize_image`` subtracts the mean and divides by the std,
#: as the ImageNet-pretrained ResNet-50 backbone expects.
IMAGENET_MEAN_RGB = (0.485, 0.456, 0.406)
IMAGENET_STD_RGB = (0.229, 0.224, 0.225)

#: The paper's pose input, (width, height), and mmpose's box padding for top-down crops.
DEFAULT_INPUT_SIZE = (192, 256)
DEFAULT_PADDING = 1.25


def box_to_center_scale(
    bbox_xywh: np.ndarray, aspect_ratio_wh: float = 0.75, padding: float = DEFAULT_PADDING
) -> tuple[np.ndarray, np.ndarray]:
    """Centre ``(2,)`` and crop size ``(2,)`` (w, h in image pixels) of a COCO box, mmpose's ``bbox_xywh2cs``.

    The shorter side is grown until ``w / h == aspect_ratio_wh`` (a wide box gets vertical padding, a tall one
    horizontal), then both are multiplied by ``padding``; the figure is never squashed.
    """
    x, y, w, h = (float(v) for v in np.asarray(bbox_xywh, dtype=np.float64).reshape(4))
    center = np.array([x + 0.5 * w, y + 0.5 * h], dtype=np.float64)
    if w > aspect_ratio_wh * h:
        h = w / aspect_ratio_wh
    else:
        w = h * aspect_ratio_wh
    return center, np.array([w, h], dtype=np.float64) * padding


def crop_affine(
    center: np.ndarray, scale_wh: np.ndarray, output_size_wh: tuple[int, int], rotation_deg: float = 0.0
) -> np.ndarray:
    """The ``(2, 3)`` affine taking the ``scale_wh`` window around ``center`` onto an ``output_size_wh`` crop.

    The window's aspect should match the output's (see :func:`box_to_center_scale`); the zoom is set by the width.
    ``rotation_deg`` turns the crop's content counter-clockwise (as seen on screen, y down) about its centre.
    """
    out_w, out_h = output_size_wh
    zoom = out_w / float(scale_wh[0])
    angle = np.deg2rad(rotation_deg)
    cos, sin = np.cos(angle) * zoom, np.sin(angle) * zoom
    linear = np.array([[cos, sin], [-sin, cos]], dtype=np.float64)
    # Pixel indices: the window's centre lands on the crop's centre, (out - 1) / 2.
    out_center = np.array([(out_w - 1) / 2.0, (out_h - 1) / 2.0])
    translation = out_center - linear @ np.asarray(center, dtype=np.float64)
    return np.concatenate([linear, translation[:, None]], axis=1)


def horizontal_flip_affine(image_width: int) -> np.ndarray:
    """The ``(2, 3)`` affine of a left-right mirror of an image ``image_width`` pixels wide (x -> W - 1 - x)."""
    return np.array([[-1.0, 0.0, image_width - 1.0], [0.0, 1.0, 0.0]])


def compose_affines(outer: np.ndarray, inner: np.ndarray) -> np.ndarray:
    """The affine applying ``inner`` first, then ``outer``."""
    full = np.vstack([inner, [0.0, 0.0, 1.0]])
    return (np.vstack([outer, [0.0, 0.0, 1.0]]) @ full)[:2]


def apply_affine(points: np.ndarray, affine: np.ndarray) -> np.ndarray:
    """Map ``(..., 2)`` (or ``(..., 2 + k)``, extra columns kept) points through a ``(2, 3)`` affine."""
    points = np.asarray(points, dtype=np.float64)
    out = points.copy()
    out[..., :2] = points[..., :2] @ affine[:, :2].T + affine[:, 2]
    return out


def crop_to_image(coords: np.ndarray, affine: np.ndarray) -> np.ndarray:
    """Map crop points ``(..., 2)`` (or ``(..., 2 + k)``: scores or visibility kept) back to the image."""
    return apply_affine(coords, cv2.invertAffineTransform(np.asarray(affine, dtype=np.float64)))


def warp_crop(
    image: np.ndarray, affine: np.ndarray, output_size_wh: tuple[int, int], pad_value: int | tuple = 0,
    antialias: bool = False,
) -> np.ndarray:
    """The crop ``(out_h, out_w, C)`` of ``image`` under ``affine`` (bilinear; outside the image: ``pad_value``).

    ``antialias``: where the affine shrinks the image (zoom below 1), the window it reads is first shrunk by that
    zoom with area averaging (``cv2.INTER_AREA``), then warped at about 1:1, so a thin stroke is averaged into the
    crop rather than sampled once every ``1 / zoom`` pixels (a 12 MP photo's figure shrinks 10-20 times into a pose
    crop: bilinear sampling alone dropped most of a pencil line). Where the zoom is 1 or more it does nothing.
    """
    if np.isscalar(pad_value):
        pad_value = (pad_value,) * (image.shape[2] if image.ndim == 3 else 1)
    affine = np.asarray(affine, dtype=np.float64)
    size = tuple(int(v) for v in output_size_wh)
    zoom = float(np.sqrt(abs(np.linalg.det(affine[:2, :2]))))
    if antialias and 0 < zoom < 1:
        image, affine = _shrunk_window(image, affine, size, zoom)
    return cv2.warpAffine(image, affine, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                          borderValue=pad_value)


def _shrunk_window(image: np.ndarray, affine: np.ndarray, size: tuple[int, int], zoom: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The part of ``image`` that the crop reads (a margin of two output pixels round it), shrunk by ``zoom`` with
    area averaging, and the affine from it to the crop."""
    width, height = size
    corners = np.array([[-2, -2], [width + 1, -2], [-2, height + 1], [width + 1, height + 1]], np.float64)
    inside = apply_affine(corners, cv2.invertAffineTransform(affine))
    x0, y0 = (max(0, int(np.floor(v))) for v in inside.min(axis=0))
    x1 = min(image.shape[1], int(np.ceil(inside[:, 0].max())) + 1)
    y1 = min(image.shape[0], int(np.ceil(inside[:, 1].max())) + 1)
    if x1 - x0 < 2 or y1 - y0 < 2:  # the crop lies (almost) off the image: nothing to average
        return image, affine
    window = image[y0:y1, x0:x1]
    small_w, small_h = max(1, round((x1 - x0) * zoom)), max(1, round((y1 - y0) * zoom))
    small = cv2.resize(window, (small_w, small_h), interpolation=cv2.INTER_AREA)
    if small.ndim < image.ndim:
        small = small[..., None]
    sx, sy = small_w / (x1 - x0), small_h / (y1 - y0)
    # Pixel centres: small pixel i covers window pixels [i / s, (i + 1) / s), centred on (i + 0.5) / s - 0.5.
    small_to_image = np.array([[1 / sx, 0.0, 0.5 / sx - 0.5 + x0], [0.0, 1 / sy, 0.5 / sy - 0.5 + y0]])
    return small, compose_affines(affine, small_to_image)


def normalize_image(crop_rgb: np.ndarray) -> np.ndarray:
    """uint8 ``(H, W, 3)`` RGB to float32 ``(3, H, W)``: scaled to [0, 1], minus ImageNet mean, over its std."""
    mean = np.asarray(IMAGENET_MEAN_RGB, dtype=np.float32) * 255.0
    inverse_std = 1.0 / (np.asarray(IMAGENET_STD_RGB, dtype=np.float32) * 255.0)
    return np.ascontiguousarray(((crop_rgb.astype(np.float32) - mean) * inverse_std).transpose(2, 0, 1))


def keypoints_to_heatmaps(
    keypoints: np.ndarray, input_size_wh: tuple[int, int], stride: int = 4, sigma: float = 2.0
) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian targets ``(K, H/stride, W/stride)`` float32 and ``target_weight`` ``(K,)`` for crop keypoints ``(K, 3)``.

    Each labelled keypoint (v > 0) gets ``exp(-d^2 / (2 sigma^2))`` (``sigma`` in heatmap pixels) centred on its
    exact sub-pixel position, not rounded to a cell. Weight 0 and an all-zero map for v = 0 and for keypoints whose
    position lies outside the heatmap; weight 1 otherwise.
    """
    keypoints = np.asarray(keypoints, dtype=np.float64)
    in_w, in_h = input_size_wh
    if in_w % stride or in_h % stride:
        raise ValueError(f"input size {input_size_wh} is not a multiple of the heatmap stride {stride}")
    width, height = in_w // stride, in_h // stride
    mu = (keypoints[:, :2] + 0.5) / stride - 0.5  # heatmap pixel indices
    inside = (mu[:, 0] >= -0.5) & (mu[:, 0] < width - 0.5) & (mu[:, 1] >= -0.5) & (mu[:, 1] < height - 0.5)
    weight = ((keypoints[:, 2] > 0) & inside).astype(np.float32)
    # Separable Gaussian: an outer product of a row and a column profile per keypoint.
    gx = np.exp(-((np.arange(width)[None, :] - mu[:, :1]) ** 2) / (2.0 * sigma**2))
    gy = np.exp(-((np.arange(height)[None, :] - mu[:, 1:]) ** 2) / (2.0 * sigma**2))
    heatmaps = (gy[:, :, None] * gx[:, None, :]).astype(np.float32)
    heatmaps *= weight[:, None, None]
    return heatmaps, weight


def heatmaps_to_keypoints(heatmaps: np.ndarray, stride: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Argmax of each map with SimpleBaseline's quarter-pixel refinement: ``coords (..., K, 2)``, ``maxvals (..., K)``.

    ``heatmaps`` is ``(..., K, H, W)``. The argmax moves 0.25 px toward its higher horizontal and vertical neighbour
    (where it has both). With ``stride=1`` coords are heatmap pixel indices; with the heatmap stride they are
    input-crop pixels, ``(j + 0.5) * stride - 0.5``. Maps whose maximum is <= 0 give coords (0, 0), as in
    SimpleBaseline; check ``maxvals``.
    """
    heatmaps = np.asarray(heatmaps, dtype=np.float32)
    *lead, height, width = heatmaps.shape
    flat = heatmaps.reshape(-1, height * width)
    index = flat.argmax(axis=1)
    maxvals = flat[np.arange(flat.shape[0]), index]
    ys, xs = np.divmod(index, width)
    coords = np.stack([xs, ys], axis=1).astype(np.float32)

    maps = heatmaps.reshape(-1, height, width)
    rows = np.arange(maps.shape[0])
    inner_x = (xs > 0) & (xs < width - 1)
    inner_y = (ys > 0) & (ys < height - 1)
    right = maps[rows, ys, np.minimum(xs + 1, width - 1)]
    left = maps[rows, ys, np.maximum(xs - 1, 0)]
    down = maps[rows, np.minimum(ys + 1, height - 1), xs]
    up = maps[rows, np.maximum(ys - 1, 0), xs]
    coords[:, 0] += np.where(inner_x, 0.25 * np.sign(right - left), 0.0)
    coords[:, 1] += np.where(inner_y, 0.25 * np.sign(down - up), 0.0)

    coords = (coords + 0.5) * stride - 0.5
    coords[maxvals <= 0] = 0.0
    return coords.reshape(*lead, 2), maxvals.reshape(*lead)
