"""ONNX export of the detector and the pose model, with an onnxruntime parity check on synthetic drawings.

The contract (what the animation module and the evaluation read; metadata keys in
:mod:`amateur_drawings.inference.metadata`):

Detector (``export_detector``), TorchScript-based exporter (``dynamo=False``; the dynamo exporter fails inside
torchvision's ``batched_nms`` / ``MultiScaleRoIAlign``), opset 17, one image per call, any height and width:

- input ``image``: float32 ``(3, H, W)``, RGB in [0, 1]; resizing (``min_size`` / ``max_size``) and ImageNet
  normalisation happen inside the graph;
- outputs, ``N`` detections sorted by decreasing score, already score-thresholded (``score_threshold``), NMS'd and
  mapped back to the input: ``boxes`` float32 ``(N, 4)`` x0, y0, x1, y1 in input pixels; ``labels`` int64 ``(N,)``
  (1 = ``class_names[1]`` = "human figure"); ``scores`` float32 ``(N,)``; ``masks`` float32 ``(N, 1, H, W)``
  probabilities, the figure being ``masks > mask_threshold`` (0.5).

Pose (``export_pose``), opset 17, one file (no external ``.onnx.data``):

- input ``image``: float32 ``(B, 3, h, w)`` with ``(w, h) = input_size_wh`` (paper: 192 x 256), RGB scaled to
  [0, 1], minus ``normalization_mean``, over ``normalization_std``; the crop of a detector box grown to
  ``aspect_ratio_wh`` 0.75 and padded by ``bbox_padding`` 1.25; any batch size;
- output ``heatmaps``: float32 ``(B, 17, h / heatmap_stride, w / heatmap_stride)`` (paper: 64 x 48), channels in
  ``keypoint_names`` order; decode with ``heatmaps_to_keypoints(heatmaps, stride=heatmap_stride)``.

Every export runs ``onnx.checker.check_model`` and a parity check of onnxruntime against torch on the given sample
inputs, written beside the model as ``MODEL.onnx.parity.json``; export fails (:class:`ExportError`, the model file
removed) when parity fails. Detector parity: the same number of detections per image and, matched one to one,
boxes within 1 px, masks (at 0.5) with IoU > 0.99 and mask probabilities within 0.05 (masks of a box thinner than
one pixel are not compared: ``THIN_BOX_PX``). The IoU leaves out pixels
whose torch probability is within 0.01 of 0.5, where float rounding alone decides the side (random-weight mask
heads put whole regions there); the strict IoU is reported too (``min_mask_iou``). An image whose detections all score
within ``SCORE_TIE_TOLERANCE`` of each other (an untrained detector with saturated scores) is checked on its count,
labels and scores only, with a warning: there rounding alone picks the boxes. Pose parity: heatmaps within
1e-4 (max abs); the decoded keypoints' differences are reported.

``quantize_int8`` adds ``MODEL.int8.onnx`` (static QDQ quantisation calibrated on generator images,
:mod:`training.quantize`) and records its agreement with the float model in the parity JSON; given a validation set
it also runs the accuracy gate and refuses (writes no INT8 file) when a metric drops by more than the limit.

The traced graph is not torchvision's ONNX path as it stands: :mod:`training.onnx_rewrites` replaces the pieces
onnxruntime ran slowly (the RoI merge, the mask paste, the pose head's transposed convolutions) by equivalents
while tracing; the parity check compares against the untouched torch model.
"""

from __future__ import annotations

import contextlib
import copy
import io
import logging
import warnings
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch import Tensor, nn

from amateur_drawings.datasets.heatmaps import heatmaps_to_keypoints
from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.util.fileio import atomic_path, atomic_write_bytes, atomic_write_json
from amateur_drawings.inference import OnnxBackend
from amateur_drawings.inference.detector import check_fixed_hw, letterbox
from amateur_drawings.inference.metadata import MASK_THRESHOLD, detector_metadata
from training.models import model_from_checkpoint, read_model_checkpoint
from training.inference import TorchBackend, model_metadata
from training.models.detector import DetectorConfig
from training.onnx_rewrites import detector_rewrites, with_phase_deconvolutions
from training.quantize import (
    INT8_GROUPS,
    INT8_MAX_LOSS_POINTS,
    accuracy_change,
    quantize_static_int8,
    synthetic_validation_set,
)

logger = logging.getLogger(__name__)

OPSET = 17
#: The opsets the export is checked at (the opset study, docs/models.md); OPSET is the contract's.
OPSETS = tuple(range(12, 22))
BOX_TOLERANCE_PX = 1.0
MASK_IOU_MIN = 0.99
#: Mask pixels whose torch probability lies within this of the 0.5 threshold are left out of the parity IoU: there a
#: float-rounding difference between the runtimes decides the side (a random mask head puts whole regions there).
#: ``MASK_PROB_TOLERANCE`` on the probabilities themselves still catches a misplaced paste.
MASK_AMBIGUITY_BAND = 0.01
MASK_PROB_TOLERANCE = 0.05
#: A detection whose reference box is thinner than this (input pixels) has no mask comparison (its box, label and score
#: still count; ``thin_boxes`` counts them): torchvision's and onnxruntime's RoIAlign sample such a sliver differently at
#: the image edge (the paper-size detector from random weights put a 0.02-px-wide box on the right edge, x = W, and the
#: two masks differed by 0.5 down the whole column). No figure fits in a box thinner than a pixel.
THIN_BOX_PX = 1.0
HEATMAP_TOLERANCE = 1e-4
#: When every kept detection of an image scores within this of the others (an untrained detector whose scores have
#: saturated, e.g. the paper's ResNet-50 from random initialisation), which boxes survive NMS and the top-k is decided
#: by float rounding alone: parity then covers the count, labels and scores, not which boxes (a warning says so).
SCORE_TIE_TOLERANCE = 1e-4


class ExportError(AmateurDrawingsError):
    """An export failed: the ONNX checker rejected the model, or onnxruntime disagrees with torch."""


def parity_path(onnx_path: str | Path) -> Path:
    return Path(f"{onnx_path}.parity.json")


def int8_path(onnx_path: str | Path) -> Path:
    path = Path(onnx_path)
    return path.with_name(f"{path.stem}.int8{path.suffix or '.onnx'}")


# --- Writing the file -----------------------------------------------------------------------------------------


def _on_cpu_for_export(model: nn.Module) -> nn.Module:
    """The model in eval mode on the CPU; a model elsewhere (a GPU) is copied, never moved under the caller."""
    if any(t.device.type != "cpu" for t in [*model.parameters(), *model.buffers()]):
        model = copy.deepcopy(model).cpu()
    return model.eval()


class _SingleImageDetector(nn.Module):
    """``image (3, H, W) -> boxes, labels, scores, masks`` around torchvision's list-of-dicts interface."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, image: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        out = self.model([image])[0]
        return out["boxes"], out["labels"], out["scores"], out["masks"]


def _checked_opset(opset: int | None) -> int:
    """``opset`` (default :data:`OPSET`) when the exporter writes it with parity (:data:`OPSETS`); else ValueError."""
    opset = OPSET if opset is None else int(opset)
    if opset not in OPSETS:
        raise ValueError(f"opset {opset}: the export is checked at opsets {OPSETS[0]}-{OPSETS[-1]} (the contract's is "
                         f"{OPSET})")
    return opset


def _torchscript_export(module: nn.Module, args: tuple, path: Path, opset: int | None = None, **options) -> None:
    with warnings.catch_warnings():
        # The TorchScript exporter warns about every traced Python branch and its own deprecation; the parity
        # check below is what tells whether the trace is right.
        warnings.simplefilter("ignore")
        exported = io.BytesIO()
        torch.onnx.export(module, args, exported, dynamo=False, opset_version=_checked_opset(opset),
                          do_constant_folding=True, **options)
    atomic_write_bytes(path, exported.getvalue())


def _own_constants(model) -> None:
    """Give every ``Identity`` of an initializer its own copy of it and drop the node.

    The TorchScript exporter shares equal constants (the zero biases of freshly initialised BatchNorm layers folded
    into their convolutions) through ``Identity`` nodes; onnxruntime's int8 fusion wants each convolution's bias as
    an initializer of its own, and leaves a float convolution between a dequantise and a quantise otherwise."""
    from onnx import numpy_helper

    initializers = {tensor.name: tensor for tensor in model.graph.initializer}
    outputs = {output.name for output in model.graph.output}
    kept = []
    for node in model.graph.node:
        if node.op_type == "Identity" and node.input[0] in initializers and node.output[0] not in outputs:
            model.graph.initializer.append(
                numpy_helper.from_array(numpy_helper.to_array(initializers[node.input[0]]), node.output[0]))
        else:
            kept.append(node)
    del model.graph.node[:]
    model.graph.node.extend(kept)


def _finish_onnx(path: Path, metadata: dict[str, str]) -> None:
    """Attach metadata, check, and rewrite ``path`` as one self-contained file."""
    import onnx

    model = onnx.load(str(path))
    _own_constants(model)
    del model.metadata_props[:]
    for key, value in metadata.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    try:
        onnx.checker.check_model(model)
    except onnx.checker.ValidationError as error:
        raise ExportError(f"{path}: onnx.checker rejected the exported model: {error}") from error
    serialized = io.BytesIO()
    onnx.save(model, serialized, save_as_external_data=False)
    atomic_write_bytes(path, serialized.getvalue())


def _write_with_parity(out_path: Path, write, check, require: bool = True) -> dict:
    """``write(tmp)`` the model, ``check(tmp) -> report``; the model lands at ``out_path`` only if parity passes
    (``require=False``: whatever the report says, for a bench timing a random model whose parity is ill-posed)."""
    out_path = Path(out_path)
    with atomic_path(out_path) as tmp:
        write(tmp)
        report = check(tmp)
        report["model"] = str(out_path)
        atomic_write_json(parity_path(out_path), report, indent=2)
        if require and not report["passed"]:
            raise ExportError(f"{out_path}: onnxruntime disagrees with torch: {report['failures'][:5]} "
                              f"(details in {parity_path(out_path)})")
    return report


# --- Detector ---------------------------------------------------------------------------------------------------


def _mask_iou(a: np.ndarray, b: np.ndarray, keep: np.ndarray | None = None) -> float:
    if keep is not None:
        a, b = a[keep], b[keep]
    union = np.logical_or(a, b).sum()
    return 1.0 if union == 0 else float(np.logical_and(a, b).sum() / union)


def compare_detections(reference: dict[str, np.ndarray], candidate: dict[str, np.ndarray]) -> dict[str, Any]:
    """Match ``candidate`` detections one to one to ``reference`` ones (nearest box, greedily, by reference score).

    Returns counts, the worst box difference (px, max over coordinates), the worst and mean mask IoU at
    :data:`MASK_THRESHOLD` (and the worst over decisive pixels, see :data:`MASK_AMBIGUITY_BAND`), label
    disagreements and the largest mask-probability difference of matched pairs (masks of boxes thinner than
    :data:`THIN_BOX_PX` left out, counted in ``thin_boxes``).
    """
    ref_boxes, cand_boxes = reference["boxes"], candidate["boxes"]
    report: dict[str, Any] = {"count_reference": int(len(ref_boxes)), "count_candidate": int(len(cand_boxes))}
    free = list(range(len(cand_boxes)))
    box_diffs, ious, decisive_ious, mask_diffs, label_mismatches, thin = [], [], [], [], 0, 0
    for i in range(len(ref_boxes)):
        if not free:
            break
        diffs = np.abs(cand_boxes[free] - ref_boxes[i]).max(axis=1)
        j = free.pop(int(diffs.argmin()))
        box_diffs.append(float(diffs.min()))
        label_mismatches += int(reference["labels"][i] != candidate["labels"][j])
        if min(ref_boxes[i][2] - ref_boxes[i][0], ref_boxes[i][3] - ref_boxes[i][1]) < THIN_BOX_PX:
            thin += 1
            continue
        ref_mask, cand_mask = reference["masks"][i, 0], candidate["masks"][j, 0]
        ref_in, cand_in = ref_mask > MASK_THRESHOLD, cand_mask > MASK_THRESHOLD
        ious.append(_mask_iou(ref_in, cand_in))
        decisive_ious.append(_mask_iou(ref_in, cand_in, np.abs(ref_mask - MASK_THRESHOLD) >= MASK_AMBIGUITY_BAND))
        mask_diffs.append(float(np.abs(ref_mask - cand_mask).max()))
    ref_scores = np.asarray(reference["scores"], np.float64)
    report["reference_score_spread"] = float(np.ptp(ref_scores)) if len(ref_scores) else 0.0
    report.update(
        matched=len(box_diffs),
        max_box_diff_px=max(box_diffs, default=0.0),
        min_mask_iou=min(ious, default=1.0),
        mean_mask_iou=float(np.mean(ious)) if ious else 1.0,
        min_decisive_mask_iou=min(decisive_ious, default=1.0),
        max_mask_prob_diff=max(mask_diffs, default=0.0),
        thin_boxes=thin,
        label_mismatches=label_mismatches,
        max_score_diff=float(np.abs(np.sort(reference["scores"])[::-1][: len(box_diffs)]
                                    - np.sort(candidate["scores"])[::-1][: len(box_diffs)]).max())
        if box_diffs else 0.0,
    )
    return report


def _scores_tied(report: dict) -> bool:
    return (report["count_reference"] > 1 and report["count_reference"] == report["count_candidate"]
            and report["reference_score_spread"] < SCORE_TIE_TOLERANCE
            and report["max_score_diff"] < SCORE_TIE_TOLERANCE)


def _detector_failures(index: int, report: dict) -> list[str]:
    failures = []
    if report["count_reference"] != report["count_candidate"]:
        failures.append(f"image {index}: {report['count_candidate']} detections, torch {report['count_reference']}")
    if report["label_mismatches"] and not _scores_tied(report):
        failures.append(f"image {index}: {report['label_mismatches']} labels differ")
    if _scores_tied(report):
        return failures
    if report["max_box_diff_px"] >= BOX_TOLERANCE_PX:
        failures.append(f"image {index}: box differs by {report['max_box_diff_px']:.3g} px (limit {BOX_TOLERANCE_PX})")
    if report["min_decisive_mask_iou"] <= MASK_IOU_MIN:
        failures.append(f"image {index}: mask IoU {report['min_decisive_mask_iou']:.4f} over pixels not within "
                        f"{MASK_AMBIGUITY_BAND} of the threshold (limit > {MASK_IOU_MIN})")
    if report["max_mask_prob_diff"] >= MASK_PROB_TOLERANCE:
        failures.append(f"image {index}: mask probabilities differ by {report['max_mask_prob_diff']:.3g} "
                        f"(limit {MASK_PROB_TOLERANCE})")
    return failures


def _check_detector(model: nn.Module, path: Path, sample_images: Sequence[Tensor], metadata: dict[str, str]) -> dict:
    # Both sides through the inference layer's backends: the ONNX one also checks the metadata just written.
    exported, reference_backend = OnnxBackend(path, "detector"), TorchBackend(model, "detector", metadata)
    images = []
    failures: list[str] = []
    for index, image in enumerate(sample_images):
        pixels = image.cpu().numpy()
        reference = reference_backend.run(pixels)
        report = compare_detections(reference, exported.run(pixels))
        report["image_hw"] = list(image.shape[1:])
        failures += _detector_failures(index, report)
        images.append(report)
    total = sum(r["count_reference"] for r in images)
    result = {
        "task": "detector", "passed": not failures, "failures": failures, "images": images,
        "total_detections": total,
        "tolerances": {"box_px": BOX_TOLERANCE_PX, "mask_iou_min": MASK_IOU_MIN, "mask_threshold": MASK_THRESHOLD,
                       "mask_ambiguity_band": MASK_AMBIGUITY_BAND, "mask_prob_max_abs": MASK_PROB_TOLERANCE,
                       "thin_box_px": THIN_BOX_PX},
    }
    tied = [index for index, report in enumerate(images) if _scores_tied(report)]
    if total == 0:
        result["warning"] = "no detections on any sample image: parity covers only the empty output"
    elif tied:
        result["warning"] = (f"images {tied}: every detection scores within {SCORE_TIE_TOLERANCE} of the others (an "
                             "untrained detector): parity covers their count, labels and scores, not which boxes")
    if "warning" in result:
        logger.warning("%s: %s", path, result["warning"])
    return result


def export_detector(
    model: nn.Module, out_path: str | Path, sample_images: Sequence[Tensor], config_sha256: str,
    opset: int = OPSET, fixed_hw: tuple[int, int] | None = None, require_parity: bool = True,
) -> dict:
    """Export a torchvision Mask R-CNN to ``out_path`` (contract: module docstring); returns the parity report.

    ``sample_images`` are float32 ``(3, H, W)`` RGB tensors in [0, 1]; the first is traced, all are checked (give
    at least two sizes to exercise the dynamic height and width). A CPU model is left in eval mode; one on another
    device is copied to the CPU first. ``fixed_hw``: a fixed-size export instead (input ``(3, H, W)`` only, both
    multiples of 32; metadata ``input_hw``): the samples are fitted into it as the predictor fits a photo
    (:func:`amateur_drawings.inference.detector.letterbox`). ``opset``: one of :data:`OPSETS`.
    ``require_parity=False`` keeps a model that fails parity (the report says so; ``bench/bench_onnx.py`` only, for
    the paper-size random detector whose proposals are decided by float rounding).
    """
    opset = _checked_opset(opset)
    if not sample_images:
        raise ValueError("export_detector needs at least one sample image for tracing and parity")
    model = _on_cpu_for_export(model)
    sample_images = [image.detach().cpu().float() for image in sample_images]
    if fixed_hw is not None:
        fixed_hw = check_fixed_hw(fixed_hw, "export --fixed-size")
        sample_images = [torch.from_numpy(letterbox(image.numpy().transpose(1, 2, 0), fixed_hw)[0])
                         for image in sample_images]
    metadata = detector_metadata(config_sha256, float(model.roi_heads.score_thresh), fixed_hw)
    detections_axes = {0: "detections"}
    size_axes = {} if fixed_hw else {2: "height", 3: "width"}

    def write(tmp: Path) -> None:
        with detector_rewrites():
            _torchscript_export(
                _SingleImageDetector(model).eval(), (sample_images[0],), tmp, opset,
                input_names=["image"], output_names=["boxes", "labels", "scores", "masks"],
                dynamic_axes={**({} if fixed_hw else {"image": {1: "height", 2: "width"}}),
                              "boxes": detections_axes, "labels": detections_axes, "scores": detections_axes,
                              "masks": {0: "detections", **size_axes}},
            )
        _finish_onnx(tmp, metadata)

    return _write_with_parity(Path(out_path), write, lambda tmp: _check_detector(model, tmp, sample_images, metadata),
                              require_parity)


# --- Pose --------------------------------------------------------------------------------------------------------


def _check_pose(model: nn.Module, path: Path, sample_images: Tensor, metadata: dict[str, str]) -> dict:
    crops = sample_images.numpy()
    reference = TorchBackend(model, "pose", metadata).run(crops)["heatmaps"]
    candidate = OnnxBackend(path, "pose").run(crops)["heatmaps"]
    result = {"task": "pose", "batch": int(sample_images.shape[0]), "input_shape": list(sample_images.shape),
              "tolerances": {"heatmap_max_abs": HEATMAP_TOLERANCE}}
    result.update(_heatmap_agreement(reference, candidate, stride=sample_images.shape[-1] / reference.shape[-1]))
    failures = []
    if candidate.shape != reference.shape:
        failures.append(f"heatmaps shape {candidate.shape}, torch {reference.shape}")
    elif result["max_abs_heatmap_diff"] >= HEATMAP_TOLERANCE:
        failures.append(f"heatmaps differ by {result['max_abs_heatmap_diff']:.3g} (limit {HEATMAP_TOLERANCE})")
    result.update(passed=not failures, failures=failures)
    return result


def _heatmap_agreement(reference: np.ndarray, candidate: np.ndarray, stride: float) -> dict:
    if reference.shape != candidate.shape:
        return {"max_abs_heatmap_diff": None, "max_keypoint_diff_px": None}  # JSON has no infinity
    ref_coords, _ = heatmaps_to_keypoints(reference, stride=stride)
    cand_coords, _ = heatmaps_to_keypoints(candidate, stride=stride)
    distance = np.linalg.norm(ref_coords - cand_coords, axis=-1)
    return {"max_abs_heatmap_diff": float(np.abs(reference - candidate).max()),
            "reference_heatmap_max_abs": float(np.abs(reference).max()),
            "max_keypoint_diff_px": float(distance.max()), "mean_keypoint_diff_px": float(distance.mean()),
            "keypoints_moved_fraction": float((distance > 0).mean())}


def export_pose(model: nn.Module, out_path: str | Path, sample_images: Tensor, config_sha256: str,
                opset: int = OPSET) -> dict:
    """Export a pose model to ``out_path`` (contract: module docstring); returns the parity report.

    ``sample_images`` is a float32 ``(B, 3, h, w)`` batch of ImageNet-normalised crops (``B >= 2`` checks that the
    batch axis is dynamic: the trace uses one crop). ``opset``: one of :data:`OPSETS`.
    """
    opset = _checked_opset(opset)
    model = _on_cpu_for_export(model)
    sample_images = sample_images.detach().cpu().float()
    height, width = sample_images.shape[-2:]
    metadata = model_metadata("pose", model, config_sha256, (int(width), int(height)))

    def write(tmp: Path) -> None:
        _torchscript_export(with_phase_deconvolutions(model), (sample_images[:1],), tmp, opset, input_names=["image"],
                            output_names=["heatmaps"], dynamic_axes={"image": {0: "batch"}, "heatmaps": {0: "batch"}})
        _finish_onnx(tmp, metadata)

    return _write_with_parity(Path(out_path), write, lambda tmp: _check_pose(model, tmp, sample_images, metadata))


# --- INT8 --------------------------------------------------------------------------------------------------------


def quantize_int8(onnx_path: str | Path, task: str, sample_inputs: Sequence[Tensor] | Tensor, *,
                  calibration_inputs: Sequence[np.ndarray] | None = None, validation=None,
                  max_loss_points: float = INT8_MAX_LOSS_POINTS, groups: Sequence[str] | None = None) -> dict:
    """Write ``MODEL.int8.onnx`` (static QDQ quantisation, :mod:`training.quantize`) and measure it against
    ``MODEL.onnx``.

    ``calibration_inputs``: detector images ``(3, H, W)`` or pose batches ``(B, 3, h, w)`` (default: generator
    images of seed 1, another seed than the samples and the validation set, at the samples' size). The agreement
    with the float model on ``sample_inputs`` is reported (pose: heatmap and keypoint differences; detector: the
    :func:`compare_detections` of each image). With ``validation`` (``(dataset, images)``, e.g.
    :func:`training.quantize.synthetic_validation_set`) the accuracy gate runs: when a metric drops by more than
    ``max_loss_points`` the INT8 file is removed and the report says ``refused``. Returns ``{"path", "ok", ...}``;
    ``ok`` is False with an ``error`` when quantisation or inference fails or the gate refuses (never raised).
    """
    onnx_path = Path(onnx_path)
    out = int8_path(onnx_path)
    report: dict[str, Any] = {"path": str(out), "method": "onnxruntime.quantization.quantize_static, QDQ, "
                              "per-channel int8 weights, uint8 activations (MinMax calibration)",
                              "groups": list(groups or INT8_GROUPS[task])}
    try:
        if calibration_inputs is None:
            calibration_inputs = _calibration_inputs(task, sample_inputs)
        report["calibration"] = {"inputs": len(calibration_inputs), "data": "generator images, seed 1"}
        float_model = OnnxBackend(onnx_path, task)
        fixed_hw = float_model.metadata.get("input_hw") if task == "detector" else None
        if fixed_hw is not None:  # a fixed-size detector: every input fitted into it, as the predictor does
            calibration_inputs = [letterbox(np.asarray(x).transpose(1, 2, 0), fixed_hw)[0] for x in calibration_inputs]
            sample_inputs = [torch.from_numpy(letterbox(image.numpy().transpose(1, 2, 0), fixed_hw)[0])
                             for image in sample_inputs]
        with atomic_path(out) as tmp:
            quantize_static_int8(onnx_path, tmp, task, calibration_inputs, groups)
            int8_model = OnnxBackend(tmp, task)
            if task == "pose":
                crops = sample_inputs.numpy()
                reference = float_model.run(crops)["heatmaps"]
                candidate = int8_model.run(crops)["heatmaps"]
                stride = sample_inputs.shape[-1] / reference.shape[-1]
                report.update(_heatmap_agreement(reference, candidate, stride=stride))
            else:
                report["images"] = [
                    compare_detections(float_model.run(image.cpu().numpy()), int8_model.run(image.cpu().numpy()))
                    for image in sample_inputs
                ]
            if validation is not None:
                dataset, images = validation
                gate = accuracy_change(onnx_path, tmp, task, dataset, images)
                gate["max_loss_points"] = max_loss_points
                report["accuracy"] = gate
                worst = max(gate["loss_points"].values())
                if worst > max_loss_points:
                    report["refused"] = True
                    raise ExportError(
                        f"{out}: INT8 loses {worst:.2f} points of "
                        f"{max(gate['loss_points'], key=gate['loss_points'].get)} on {gate['data']} "
                        f"(limit {max_loss_points}): not written; the float model stands")
        report["ok"] = True
        report["size_bytes"] = out.stat().st_size
        report["float_size_bytes"] = onnx_path.stat().st_size
    except Exception as error:  # quantisation support differs per op and ORT version; the float model stands
        logger.warning("%s: int8 quantisation failed: %s", onnx_path, error)
        report.update(ok=False, error=f"{type(error).__name__}: {error}")
        with contextlib.suppress(FileNotFoundError):
            out.unlink()
    return report


def _calibration_inputs(task: str, sample_inputs, count: int = 8) -> list[np.ndarray]:
    if task == "pose":
        batch, _, height, width = sample_inputs.shape
        crops = synthetic_pose_crops(4 * count, (int(width), int(height)), seed=1).numpy()
        return [crops[start:start + 8] for start in range(0, len(crops), 8)]
    long_side = max(max(image.shape[1:]) for image in sample_inputs)
    return [image.numpy() for image in synthetic_detector_images(count, long_side_px=int(long_side), seed=1)]


# --- Sample inputs from synthetic drawings -------------------------------------------------------------------------


def synthetic_detector_images(count: int = 2, long_side_px: int = 256, seed: int = 0) -> list[Tensor]:
    """``count`` synthetic drawing photos as float32 ``(3, H, W)`` tensors in [0, 1] (sizes differ between them)."""
    from amateur_drawings.synth import SynthConfig, generate_sample

    images = []
    for index in range(count):
        config = SynthConfig.model_validate({"photo": {"image_long_side_px": max(64, long_side_px - 16 * index)}})
        pixels = generate_sample(index, seed, config).image
        images.append(torch.from_numpy(np.ascontiguousarray(pixels.transpose(2, 0, 1))).float() / 255.0)
    return images


def synthetic_pose_crops(count: int = 2, input_size_wh: tuple[int, int] = (192, 256), seed: int = 0) -> Tensor:
    """``(count, 3, h, w)`` normalised crops of synthetic figures, cut by the pose predictor's pre-processing with
    the values an export of that input size carries."""
    from amateur_drawings.inference.pose import pose_crop
    from amateur_drawings.inference.metadata import parse_metadata, pose_metadata
    from amateur_drawings.synth import SynthConfig, generate_sample

    metadata = parse_metadata(pose_metadata("", tuple(input_size_wh), 4))
    config = SynthConfig.model_validate({"photo": {"image_long_side_px": 2 * max(input_size_wh)}})
    crops = []
    index = 0
    while len(crops) < count:
        sample = generate_sample(index, seed, config)
        for figure in sample.figures[: count - len(crops)]:
            crop, _ = pose_crop(sample.image, figure.bbox_xywh, tuple(input_size_wh), metadata["aspect_ratio_wh"],
                                metadata["bbox_padding"], metadata["normalization_mean"], metadata["normalization_std"])
            crops.append(crop)
        index += 1
    return torch.from_numpy(np.stack(crops))


# --- Checkpoints ---------------------------------------------------------------------------------------------------


def export_checkpoint(checkpoint_path: str | Path, out_path: str | Path, *, quantize: bool = False,
                      num_samples: int = 2, seed: int = 0, int8_max_loss_points: float = INT8_MAX_LOSS_POINTS,
                      int8_validation_images: int = 12, fixed_hw: tuple[int, int] | None = None,
                      opset: int = OPSET) -> dict:
    """Export a model checkpoint (``training.models`` format) to ONNX with parity on synthetic drawings
    (``fixed_hw``: a fixed-size detector, :func:`export_detector`; ``opset``: one of :data:`OPSETS`).

    Returns the parity report (also in ``MODEL.onnx.parity.json``), with an ``int8`` section when ``quantize``:
    the calibrated INT8 copy, judged on ``int8_validation_images`` synthetic validation photos (seed 2) and refused
    (not written, ``ok`` False) when it loses more than ``int8_max_loss_points``.
    """
    task, model, config, payload_sha = model_from_checkpoint(
        read_model_checkpoint(checkpoint_path), source=str(checkpoint_path)
    )
    if isinstance(config, DetectorConfig):
        samples: Any = synthetic_detector_images(num_samples, long_side_px=min(config.min_size, 512), seed=seed)
        report = export_detector(model, out_path, samples, payload_sha, opset, fixed_hw)
    else:
        if fixed_hw is not None:
            raise ExportError(f"{checkpoint_path}: a pose model's input is fixed already "
                              f"({config.input_size_wh[0]}x{config.input_size_wh[1]}, width x height): no --fixed-size")
        samples = synthetic_pose_crops(num_samples, config.input_size_wh, seed=seed)
        report = export_pose(model, out_path, samples, payload_sha, opset)
    report["checkpoint"] = str(checkpoint_path)
    if quantize:
        long_side = max(config.max_size, 256) if isinstance(config, DetectorConfig) else 2 * max(config.input_size_wh)
        validation = synthetic_validation_set(int8_validation_images, long_side, seed=2)
        report["int8"] = quantize_int8(out_path, task, samples, validation=validation,
                                       max_loss_points=int8_max_loss_points)
    atomic_write_json(parity_path(out_path), report, indent=2)
    return report

