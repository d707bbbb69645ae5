"""Stand-in ONNX models for the torch-free tests: constant graphs that honour the exporter's contract (input
``image``, the detector's ``boxes``/``labels``/``scores``/``masks`` or the pose model's ``heatmaps``, and the
metadata the predictors read). Imported by name (``from onnx_stand_ins import ...``): ``tests/`` is on the path
through ``tests/conftest.py``."""

from __future__ import annotations

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from amateur_drawings.inference.metadata import detector_metadata


def constant_model(path, outputs: dict[str, np.ndarray], input_shape: list, metadata: dict) -> str:
    """An ONNX graph with input ``image`` whose outputs are the given constants; checked, saved at ``path``."""
    nodes = [helper.make_node("Constant", [], [name], value=numpy_helper.from_array(value, name=f"{name}_value"))
             for name, value in outputs.items()]
    dtype = {np.dtype(np.float32): TensorProto.FLOAT, np.dtype(np.int64): TensorProto.INT64}
    graph = helper.make_graph(
        nodes, "stand_in",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, input_shape)],
        [helper.make_tensor_value_info(name, dtype[value.dtype], list(value.shape)) for name, value in outputs.items()],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    helper.set_model_props(model, metadata)
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return str(path)


def detector_model(path, boxes_xyxy, scores, masks) -> str:
    """A detector that returns these boxes (x0, y0, x1, y1), scores and ``(N, H, W)`` or ``(N, 1, H, W)`` mask
    probabilities for any input, all labelled "human figure"."""
    n = len(scores)
    masks = np.asarray(masks, np.float32)
    return constant_model(path, {
        "boxes": np.asarray(boxes_xyxy, np.float32).reshape(n, 4),
        "labels": np.ones(n, np.int64),
        "scores": np.asarray(scores, np.float32),
        "masks": masks.reshape(n, 1, *masks.shape[-2:]),
    }, [3, "height", "width"], detector_metadata("stand-in", 0.5))
