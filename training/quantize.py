"""INT8 copies of exported models: static QDQ quantisation calibrated on generator images, and the accuracy gate
that decides whether the copy is written.

Method (onnxruntime's ``quantize_static``): per-channel symmetric int8 weights of 7 bits (``reduce_range``, see
below), per-tensor asymmetric uint8
activations whose ranges come from running the float model on calibration inputs (MinMax), in the QDQ format that
onnxruntime fuses into ``QLinearConv`` / ``QGemm`` / ``QLinearAdd`` kernels. Dynamic quantisation (the toolkit's
first INT8 path) quantises activations on every call and ran slower than float on this CPU.

What is quantised (:data:`INT8_GROUPS`, by the exporter's node names): the trunk and the heavy heads, where the
multiply-adds are: the detector's ResNet, FPN, RPN 3 x 3 conv, box MLP and mask convs; the pose model's ResNet and
deconvolution head. What stays float: the layers whose outputs are read as numbers rather than passed on, the RPN
objectness and box deltas, the box classifier and regressor, the mask logits and the pose heatmaps (small, and an
int8 step there moves scores, boxes and argmaxes directly), and everything outside those groups (box decoding, NMS,
the mask paste).

Why 7-bit weights: onnxruntime's uint8 x int8 kernels on x86 without VNNI (this machine's AVX2) multiply with
VPMADDUBSW, which adds the products in pairs into int16 and saturates past 32,767: 255 x 127 x 2 = 64,770 at 8 bits,
255 x 63 x 2 = 32,130 at 7. The stem convolution reads the image, whose uint8 codes fill the whole range; with 8-bit
weights a trained detector lost 17 box and 19 mask mAP points and a trained pose model 2.3 keypoint mAP points on
the synthetic validation set, against none with 7-bit weights (the same kernels, so the same speed). onnxruntime's
documentation gives ``reduce_range`` as the remedy for this saturation.

Calibration inputs are generator images of a seed other than the ones the gate judges on. The gate
(:func:`accuracy_change`) compares the float and the INT8 model on synthetic validation images with exact ground
truth: box and mask mAP for the detector, keypoint mAP and PCK@0.1 (of the ground-truth box, on ground-truth boxes)
for the pose model; the INT8 file is kept only when no metric drops by more than ``max_loss_points``
(:data:`INT8_MAX_LOSS_POINTS` by default, in points of 100).
"""

from __future__ import annotations

import contextlib
import logging
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from amateur_drawings.inference import OnnxBackend
from amateur_drawings.util.fileio import atomic_path

logger = logging.getLogger(__name__)

#: The largest drop (points of 100) of any gate metric an INT8 copy may have against its float model.
INT8_MAX_LOSS_POINTS = 1.0

#: Node-name prefixes (TorchScript exporter names) of the layers quantised, per task.
INT8_GROUPS: dict[str, tuple[str, ...]] = {
    "detector": ("/model/backbone/body/", "/model/backbone/fpn/", "/model/rpn/head/conv/",
                 "/model/roi_heads/box_head/", "/model/roi_heads/mask_head/"),
    "pose": ("/backbone/", "/deconv/"),
}
#: Op types quantised inside those groups: the multiply-adds, and the ops between them that onnxruntime runs on
#: uint8 (or passes its QDQ pairs through), so no dequantise / quantise pair sits between two int8 convolutions.
INT8_OP_TYPES = ("Conv", "Gemm", "Add", "Relu", "MaxPool", "Resize", "Concat", "Slice", "Reshape", "Transpose", "Pad",
                 "Flatten")


def int8_nodes(model, task: str, groups: Sequence[str] | None = None) -> list[str]:
    """Names of the nodes of ``model`` (an ``onnx.ModelProto``) quantised for ``task``."""
    prefixes = tuple(INT8_GROUPS[task] if groups is None else groups)
    return [node.name for node in model.graph.node
            if node.op_type in INT8_OP_TYPES and node.name.startswith(prefixes)]


class _Inputs:
    """onnxruntime's ``CalibrationDataReader`` protocol over a list of model inputs."""

    def __init__(self, inputs: Iterable[np.ndarray]):
        self._inputs = iter([{"image": np.ascontiguousarray(x, dtype=np.float32)} for x in inputs])

    def get_next(self) -> dict | None:
        return next(self._inputs, None)

    def __len__(self) -> int:  # pragma: no cover - some onnxruntime versions ask
        return 0


def quantize_static_int8(float_path: str | Path, out_path: str | Path, task: str,
                         calibration_inputs: Sequence[np.ndarray], groups: Sequence[str] | None = None) -> None:
    """Write the QDQ INT8 copy of ``float_path`` to ``out_path`` (metadata copied), calibrated on
    ``calibration_inputs``: detector images ``(3, H, W)`` one at a time, or pose batches ``(B, 3, h, w)``."""
    import onnx
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static

    float_path, out_path = Path(float_path), Path(out_path)
    source = onnx.load(str(float_path))
    nodes = int8_nodes(source, task, groups)
    if not nodes:
        raise ValueError(f"{float_path}: no node of the {task} groups {groups or INT8_GROUPS[task]} to quantise")
    with atomic_path(out_path) as tmp:
        with _quiet_root_logger():
            quantize_static(
                str(float_path), str(tmp), _Inputs(calibration_inputs), quant_format=QuantFormat.QDQ,
                op_types_to_quantize=list(INT8_OP_TYPES), nodes_to_quantize=nodes, per_channel=True,
                activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                calibrate_method=CalibrationMethod.MinMax,
                reduce_range=True, extra_options={"ActivationSymmetric": False, "WeightSymmetric": True},
            )
        quantized = onnx.load(str(tmp))
        del quantized.metadata_props[:]
        quantized.metadata_props.extend(source.metadata_props)
        onnx.save(quantized, str(tmp), save_as_external_data=False)


@contextlib.contextmanager
def _quiet_root_logger():
    root = logging.getLogger()
    level = root.level
    root.setLevel(logging.ERROR)
    try:
        yield
    finally:
        root.setLevel(level)


# --- The accuracy gate ---------------------------------------------------------------------------------------------


def _detector_metrics(model_path: Path, dataset, images: Sequence[np.ndarray]) -> dict[str, float]:
    from amateur_drawings.coco.evaluation import evaluate_results
    from amateur_drawings.coco.masks import mask_to_rle
    from amateur_drawings.inference import DetectorPredictor

    predictor = DetectorPredictor(OnnxBackend(model_path, "detector"), detection_long_side_px=None)
    results = []
    for image_id, image in zip(dataset.image_ids, images):
        detections = predictor(image)
        for index in range(len(detections)):
            x0, y0, x1, y1 = (float(v) for v in detections.boxes_xyxy[index])
            results.append({"image_id": int(image_id), "category_id": 1, "score": float(detections.scores[index]),
                            "bbox": [x0, y0, x1 - x0, y1 - y0], "segmentation": mask_to_rle(detections.mask(index))})
    metrics = evaluate_results(dataset, results, iou_types=("bbox", "segm"))
    return {"box_map": 100.0 * metrics["bbox"]["mAP"], "mask_map": 100.0 * metrics["segm"]["mAP"]}


def _pose_metrics(model_path: Path, dataset, images: Sequence[np.ndarray]) -> dict[str, float]:
    from amateur_drawings.coco.evaluation import evaluate_results
    from amateur_drawings.inference import PosePredictor

    predictor = PosePredictor(OnnxBackend(model_path, "pose"))
    results, correct, labelled = [], 0, 0
    for image_id, image in zip(dataset.image_ids, images):
        annotations = dataset.annotations_for(image_id)
        if not annotations:
            continue
        boxes = np.array([a.bbox_xywh for a in annotations], np.float64)
        keypoints = predictor(image, boxes)
        for annotation, predicted in zip(annotations, keypoints):
            results.append({"image_id": int(image_id), "category_id": 1, "score": float(predicted[:, 2].mean()),
                            "keypoints": [float(v) for v in np.column_stack([predicted[:, :2],
                                                                              np.ones(len(predicted))]).ravel()]})
            truth = np.asarray(annotation.keypoints, np.float64).reshape(-1, 3)
            visible = truth[:, 2] > 0
            error = np.linalg.norm(predicted[visible, :2] - truth[visible, :2], axis=1)
            correct += int((error <= 0.1 * max(annotation.bbox_xywh[2], annotation.bbox_xywh[3])).sum())
            labelled += int(visible.sum())
    metrics = evaluate_results(dataset, results, iou_types=("keypoints",))
    return {"keypoint_map": 100.0 * metrics["keypoints"]["mAP"],
            "pck_0.1": 100.0 * correct / labelled if labelled else 0.0}


def synthetic_validation_set(count: int, long_side_px: int, seed: int = 2):
    """``(dataset, images)``: ``count`` generator photos with their exact ground truth as an in-memory COCO dataset,
    and the photos (RGB uint8) in its image order."""
    from amateur_drawings.coco.dataset import CocoDataset
    from amateur_drawings.coco.schema import CATEGORY_ID, category_dict
    from amateur_drawings.synth import SynthConfig, generate_sample

    config = SynthConfig.model_validate({"photo": {"image_long_side_px": int(long_side_px)}})
    images, records, annotations = [], [], []
    for index in range(count):
        sample = generate_sample(index, seed, config)
        height, width = sample.image.shape[:2]
        images.append(sample.image)
        records.append({"id": index + 1, "file_name": f"{index:06d}.jpg", "width": width, "height": height})
        for figure in sample.figures:
            keypoints = np.asarray(figure.keypoints, np.float64)
            annotations.append({
                "id": len(annotations) + 1, "image_id": index + 1, "category_id": CATEGORY_ID,
                "bbox": [float(v) for v in figure.bbox_xywh], "area": float(figure.mask.sum()), "iscrowd": 0,
                "segmentation": [[float(v) for v in figure.polygon]],
                "keypoints": [float(v) for v in keypoints.ravel()], "num_keypoints": int((keypoints[:, 2] > 0).sum()),
            })
    coco = {"images": records, "annotations": annotations, "categories": [category_dict()]}
    return CocoDataset.from_dict(coco, source=f"synthetic validation (seed {seed})", lenient=True), images


def accuracy_change(float_path: str | Path, int8_path: str | Path, task: str, dataset, images: Sequence[np.ndarray],
                    name: str = "synthetic validation") -> dict[str, Any]:
    """Gate metrics of both models on ``dataset`` (a COCO dataset with ground truth; ``images`` its RGB photos in
    its image order): ``{"data", "float": {...}, "int8": {...}, "loss_points": {metric: float - int8}}``."""
    measure = _detector_metrics if task == "detector" else _pose_metrics
    float_metrics = measure(Path(float_path), dataset, images)
    int8_metrics = measure(Path(int8_path), dataset, images)
    return {"data": name, "images": len(images), "float": float_metrics, "int8": int8_metrics,
            "loss_points": {key: float_metrics[key] - int8_metrics[key] for key in float_metrics}}
