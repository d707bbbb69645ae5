"""The metadata every exported ONNX model carries, and its reader; torch-free (the animation path imports this).

An exported model's ``metadata_props`` hold everything a consumer needs to feed it and decode it without this
toolkit's training code. All values are strings; those in :data:`JSON_KEYS` are JSON. Keys:

=========================  =========================================================================================
``amateur_drawings.task``  ``"detector"`` or ``"pose"``
``metadata_version``       ``"1"``: this table's version
``class_names``            ``["background", "human figure"]``: label ``i`` of the detector is ``class_names[i]``
``keypoint_names``         the 17 COCO keypoint names, in heatmap-channel order
``skeleton``               0-based keypoint index pairs (COCO's skeleton)
``flip_index``             ``flip_index[k]``: the keypoint that ``k`` becomes in a mirrored image
``input_format``           detector: ``"RGB float32 CHW in [0,1]"``; pose: ``"RGB float32 NCHW ImageNet-normalised"``
``normalization_mean``     pose: ``[0.485, 0.456, 0.406]``, subtracted from RGB scaled to [0, 1]
``normalization_std``      pose: ``[0.229, 0.224, 0.225]``, divided after
``input_size_wh``          pose: ``[192, 256]``, the crop's width and height
``heatmap_stride``         pose: ``4``; heatmap pixel ``j`` is centred on crop pixel ``(j + 0.5) * stride - 0.5``
``flip_test``              pose, optional (true when absent): average with the mirrored crop's heatmaps (mmpose's
                           ``test_cfg.flip_test``); :class:`amateur_drawings.inference.PosePredictor` reads it
``bbox_padding``           ``1.25``: the detector's box is grown by this for the pose crop
``aspect_ratio_wh``        ``0.75``: ... after its short side is grown to this width / height (pose: the input's)
``score_threshold``        detector: the box score below which detections were dropped inside the graph
``mask_threshold``         detector: ``0.5``; a mask pixel belongs to the figure when its probability exceeds it
``input_hw``               detector, optional: ``[H, W]`` of a fixed-size export (multiples of 32); absent, the
                           input takes any height and width. :func:`amateur_drawings.inference.detector.letterbox`
                           fits the image into it (top left) and pads with ``normalization_mean``
``config_sha256``          the hash of the training run's resolved config
``toolkit_version``        ``amateur_drawings.__version__`` of the exporting toolkit
=========================  =========================================================================================

The pose crop is :func:`amateur_drawings.datasets.heatmaps.box_to_center_scale` (padding, aspect ratio) then
:func:`~amateur_drawings.datasets.heatmaps.crop_affine`; decoding is
:func:`~amateur_drawings.datasets.heatmaps.heatmaps_to_keypoints` with ``stride=heatmap_stride``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import Any

from amateur_drawings import __version__
from amateur_drawings.coco.schema import KEYPOINT_NAMES, SKELETON, flip_index
from amateur_drawings.datasets.heatmaps import DEFAULT_PADDING, IMAGENET_MEAN_RGB, IMAGENET_STD_RGB
from amateur_drawings.errors import AmateurDrawingsError

TASK_KEY = "amateur_drawings.task"
METADATA_VERSION = "1"
DETECTOR_INPUT_FORMAT = "RGB float32 CHW in [0,1]"
POSE_INPUT_FORMAT = "RGB float32 NCHW ImageNet-normalised"
ASPECT_RATIO_WH = 0.75
MASK_THRESHOLD = 0.5

#: Keys whose values are JSON (the others are plain strings).
JSON_KEYS = frozenset({
    "class_names", "keypoint_names", "skeleton", "flip_index", "normalization_mean", "normalization_std",
    "input_size_wh", "heatmap_stride", "flip_test", "bbox_padding", "aspect_ratio_wh", "score_threshold",
    "mask_threshold", "input_hw",
})
COMMON_KEYS = (
    TASK_KEY, "metadata_version", "class_names", "keypoint_names", "skeleton", "flip_index", "input_format",
    "bbox_padding", "aspect_ratio_wh", "config_sha256", "toolkit_version",
)
REQUIRED_KEYS: dict[str, tuple[str, ...]] = {
    "detector": COMMON_KEYS + ("score_threshold", "mask_threshold"),
    "pose": COMMON_KEYS + ("normalization_mean", "normalization_std", "input_size_wh", "heatmap_stride"),
}


class ModelMetadataError(AmateurDrawingsError):
    """An ONNX model lacks this toolkit's metadata or has a malformed value."""


def _common(task: str, input_format: str, config_sha256: str) -> dict[str, Any]:
    return {
        TASK_KEY: task, "metadata_version": METADATA_VERSION, "class_names": ["background", "human figure"],
        "keypoint_names": list(KEYPOINT_NAMES), "skeleton": [list(pair) for pair in SKELETON],
        "flip_index": flip_index(), "input_format": input_format, "bbox_padding": DEFAULT_PADDING,
        "aspect_ratio_wh": ASPECT_RATIO_WH, "config_sha256": config_sha256, "toolkit_version": __version__,
    }


def detector_metadata(config_sha256: str, score_threshold: float,
                      input_hw: tuple[int, int] | None = None) -> dict[str, str]:
    """The string metadata of an exported detector (``input_hw``: a fixed-size export's input)."""
    values = {**_common("detector", DETECTOR_INPUT_FORMAT, config_sha256),
              "score_threshold": float(score_threshold), "mask_threshold": MASK_THRESHOLD}
    if input_hw is not None:
        values["input_hw"] = [int(v) for v in input_hw]
    return encode_metadata(values)


def pose_metadata(config_sha256: str, input_size_wh: tuple[int, int], heatmap_stride: int) -> dict[str, str]:
    """The string metadata of an exported pose model."""
    values = {**_common("pose", POSE_INPUT_FORMAT, config_sha256),
              "normalization_mean": list(IMAGENET_MEAN_RGB), "normalization_std": list(IMAGENET_STD_RGB),
              "input_size_wh": [int(v) for v in input_size_wh], "heatmap_stride": int(heatmap_stride),
              "flip_test": True,
              # The training crops' aspect is the input's (datasets.pose); 0.75 for the paper's 192 x 256.
              "aspect_ratio_wh": int(input_size_wh[0]) / int(input_size_wh[1])}
    return encode_metadata(values)


def encode_metadata(values: Mapping[str, Any]) -> dict[str, str]:
    """Values to strings: JSON for :data:`JSON_KEYS`, ``str`` for the rest."""
    return {key: json.dumps(value) if key in JSON_KEYS else str(value) for key, value in values.items()}


def parse_metadata(props: Mapping[str, str], source: str = "model") -> dict[str, Any]:
    """String metadata (``onnxruntime``'s ``custom_metadata_map`` or ONNX ``metadata_props``) to values.

    Raises :class:`ModelMetadataError` naming ``source`` when the task is unknown, a required key is missing or a
    JSON value does not parse. Keys this toolkit does not know are kept as strings.
    """
    task = props.get(TASK_KEY)
    if task not in REQUIRED_KEYS:
        raise ModelMetadataError(
            f"{source}: metadata {TASK_KEY!r} is {task!r}, expected one of {sorted(REQUIRED_KEYS)} "
            "(not a model exported by amateur-drawings?)"
        )
    missing = [key for key in REQUIRED_KEYS[task] if key not in props]
    if missing:
        raise ModelMetadataError(f"{source}: {task} model metadata lacks keys {missing}")
    values: dict[str, Any] = {}
    for key, text in props.items():
        if key in JSON_KEYS:
            try:
                values[key] = json.loads(text)
            except json.JSONDecodeError as error:
                raise ModelMetadataError(f"{source}: metadata {key!r} is not JSON: {text!r} ({error})") from None
        else:
            values[key] = text
    return values


def read_metadata(path: str | os.PathLike) -> dict[str, Any]:
    """The parsed metadata of the ONNX file at ``path`` (see the module docstring for the keys)."""
    import onnx  # protobuf only, no torch

    try:
        model = onnx.load(os.fspath(path), load_external_data=False)
    except Exception as error:
        raise ModelMetadataError(f"{path}: cannot be read as an ONNX model: {error}") from error
    return parse_metadata({prop.key: prop.value for prop in model.metadata_props}, source=str(path))
