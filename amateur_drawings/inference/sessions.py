"""The one place that builds onnxruntime sessions, and the ONNX backend of the predictors (torch-free).

Threads: ``threads=None`` leaves onnxruntime's default (one intra-op thread per core); evaluation workers that run
one process per core pass ``threads=1``. Inter-op threads: one (the exported graphs are chains; sequential execution).
Spinning: off unless asked (``spinning=True``): onnxruntime's intra-op workers otherwise busy-wait after each
parallel op, which on a shared or oversubscribed machine burns the cores other processes (and the next op) need;
with one thread there are no workers and the setting does nothing. Graph optimisation: every level
(``ORT_ENABLE_ALL``: constant folding, Conv/Gemm + activation fusion, the NCHWc layout for convolutions), done when
the session is built, so the file on disk stays a standard ONNX model any runtime reads. Profiling
(``profile_prefix``): onnxruntime's per-node timings, written by ``session.end_profiling()`` (``bench/bench_onnx.py
--profile`` sums them per op type). Providers: CPU unless given (e.g. ``["CUDAExecutionProvider",
"CPUExecutionProvider"]``); a provider this onnxruntime build lacks is an error naming what it has.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.inference.metadata import TASK_KEY, parse_metadata

DEFAULT_PROVIDERS: tuple[str, ...] = ("CPUExecutionProvider",)


class ModelError(AmateurDrawingsError):
    """A model file cannot be loaded, is for another role, or gives outputs that break its contract."""


def onnx_session(path: str | os.PathLike, threads: int | None = None,
                 providers: Sequence[str] | None = None, spinning: bool = False, profile_prefix: str | None = None):
    """An ``onnxruntime.InferenceSession`` of ``path`` (warnings silenced; see the module docstring)."""
    import onnxruntime

    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: no such ONNX model")
    options = onnxruntime.SessionOptions()
    options.log_severity_level = 3
    options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.execution_mode = onnxruntime.ExecutionMode.ORT_SEQUENTIAL
    options.inter_op_num_threads = 1
    if threads is not None:
        options.intra_op_num_threads = int(threads)
    options.add_session_config_entry("session.intra_op.allow_spinning", "1" if spinning else "0")
    if profile_prefix is not None:
        options.enable_profiling = True
        options.profile_file_prefix = str(profile_prefix)
    wanted = list(providers or DEFAULT_PROVIDERS)
    missing = [p for p in wanted if p not in onnxruntime.get_available_providers()]
    if missing:
        raise ModelError(f"{path}: onnxruntime has no {missing} (available: {onnxruntime.get_available_providers()})")
    check_external_data(path)
    try:
        return onnxruntime.InferenceSession(str(path), sess_options=options, providers=wanted)
    except Exception as error:  # onnxruntime raises its own exception types for corrupt or unsupported graphs
        raise ModelError(f"{path}: cannot load ONNX model: {error}") from None


def check_external_data(path: str | os.PathLike) -> None:
    """Refuse a model whose tensors name external data outside its own folder (an absolute ``location``, one that
    climbs out with ``..``, or a link that leaves), before any runtime opens it: onnxruntime checks this itself
    only from 1.32, and a model file is data. Files without external data (ours) cost one scan of their bytes."""
    import mmap

    path = Path(path)
    with open(path, "rb") as handle:
        try:
            with mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ) as view:
                if view.find(b"location") < 0:
                    return
        except ValueError:  # an empty file: onnxruntime names it
            return
    import onnx  # protobuf only, no torch

    try:
        model = onnx.load(os.fspath(path), load_external_data=False)
    except Exception as error:
        raise ModelError(f"{path}: cannot be read as an ONNX model: {str(error)[:200]}") from None
    folder = os.path.realpath(path.parent)
    for tensor in _tensors(model.graph):
        if tensor.data_location != onnx.TensorProto.EXTERNAL:
            continue
        location = next((entry.value for entry in tensor.external_data if entry.key == "location"), "")
        target = os.path.realpath(os.path.join(folder, location))
        if not location or os.path.isabs(location) or os.path.commonpath([target, folder]) != folder:
            raise ModelError(f"{path}: tensor {tensor.name!r} names external data {location!r} outside the model's "
                             f"folder; refused")


def _tensors(graph):
    """Every tensor of a graph: initializers, and the tensor attributes of its nodes and their subgraphs."""
    import onnx

    stack = [graph]
    while stack:
        current = stack.pop()
        yield from current.initializer
        yield from (sparse.values for sparse in current.sparse_initializer)
        for node in current.node:
            for attribute in node.attribute:
                if attribute.type == onnx.AttributeProto.TENSOR:
                    yield attribute.t
                yield from attribute.tensors
                if attribute.type == onnx.AttributeProto.GRAPH:
                    stack.append(attribute.g)
                stack.extend(attribute.graphs)


def check_task(metadata: dict[str, Any], task: str, source: str) -> None:
    if metadata.get(TASK_KEY) != task:
        raise ModelError(f"{source}: metadata {TASK_KEY}={metadata.get(TASK_KEY)!r}, expected {task!r} "
                         "(was it exported by `amateur-drawings` for this role?)")


class OnnxBackend:
    """An exported model run by onnxruntime: ``run(image) -> {output name: array}``; ``metadata`` parsed."""

    def __init__(self, path: str | os.PathLike, task: str, threads: int | None = None,
                 providers: Sequence[str] | None = None):
        self.source = str(path)
        self.session = onnx_session(path, threads, providers)
        props = dict(self.session.get_modelmeta().custom_metadata_map)
        check_task(props, task, self.source)
        self.metadata = parse_metadata(props, source=self.source)
        inputs = [(i.name, i.type) for i in self.session.get_inputs()]
        if [name for name, _ in inputs] != ["image"]:
            raise ModelError(f"{self.source}: the model's inputs are {[name for name, _ in inputs]}; a {task} model "
                             f"exported by amateur-drawings has one input, 'image'")
        if inputs[0][1] != "tensor(float)":
            raise ModelError(f"{self.source}: input 'image' is {inputs[0][1]}, expected tensor(float)")
        self.output_names = [o.name for o in self.session.get_outputs()]

    def run(self, image: np.ndarray) -> dict[str, np.ndarray]:
        outputs = self.session.run(None, {"image": np.ascontiguousarray(image, dtype=np.float32)})
        return dict(zip(self.output_names, outputs))
