"""One way to run a model (detectron2's ``DefaultPredictor``): a predictor per model kind owns the pre-processing
read from the model's metadata (:mod:`amateur_drawings.inference.metadata`), the forward pass through a backend and the
post-processing. ``eval``, ``animate`` and the export parity check all go through here.

- :class:`DetectorPredictor` (:mod:`.detector`): photo -> :class:`Detections` in the photo's frame; detection runs
  on a copy resized to ``detection_long_side_px`` (default 1,000 px, as the reference implementation).
- :class:`PosePredictor` (:mod:`.pose`): photo + boxes -> ``(N, 17, 3)`` keypoints, with the flip test.
- Backends: :class:`OnnxBackend` (onnxruntime, torch-free: what ``animate`` uses) built by :func:`onnx_session`, the
  one place that makes an onnxruntime session; the torch-checkpoint backend lives in :mod:`training.inference`
  (it needs ``training.models``), and :func:`training.inference.load_predictor` opens ``.pth`` and ``.onnx`` alike.

Importing this package imports no torch.
"""

from amateur_drawings.inference.detector import (
    DEFAULT_DETECTION_LONG_SIDE_PX, MIN_PHOTO_SIDE_PX, Backend, DetectorPredictor, Detections, check_photo,
    resized_for_detection,
)
from amateur_drawings.inference.pose import PosePredictor
from amateur_drawings.inference.sessions import ModelError, OnnxBackend, onnx_session

__all__ = [
    "Backend", "DEFAULT_DETECTION_LONG_SIDE_PX", "Detections", "DetectorPredictor", "MIN_PHOTO_SIDE_PX", "ModelError",
    "OnnxBackend", "PosePredictor", "check_photo", "onnx_session", "resized_for_detection",
]
