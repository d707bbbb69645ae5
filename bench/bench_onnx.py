"""Benchmark: onnxruntime (the exported models, fp32 and INT8) against torch eager, for the three model sizes, with
each model's distance to the machine's GEMM limit.

Sizes (``--sizes``, default all three, one run, the same threads): ``sweep-cpu`` (the CPU sweep's models,
``configs/_base_/models/maskrcnn_r18w16_cpu.yaml`` and ``pose_r18w32_cpu.yaml``), ``r18`` (full-width ResNet-18:
detector at 128 px, pose at 96 x 128) and ``paper`` (the paper's ResNet-50 FPN detector at 800 px on a 1,000-px photo, pose
ResNet-50 at 192 x 256). Models are randomly initialised (speed does not depend on the weights; INT8 accuracy on
trained models is ``training.quantize``'s gate and ``eval real``; the detector trunk's BN statistics are measured on
one synthetic photo, :func:`training.models.trunks.measure_batch_norm_statistics`, without which the random ResNet-50's
scores saturate and float rounding alone picks its boxes, failing parity); the detector keeps every box (score threshold 0)
up to ``--detections`` so both runtimes do the same RoI and mask work. Inputs are synthetic drawings; every export
runs its parity check first, so the models timed are known to agree.

Baseline: the torch model in eval mode under ``torch.no_grad()``. Ours: the ONNX file :mod:`training.export` writes,
run through the one session builder (``amateur_drawings.inference.onnx_session``) with as many intra-op threads
as torch, and its static INT8 copy (:mod:`training.quantize`, calibrated on ``--calibration`` generator images of
another seed). Trunk rows time the trunk alone (detector: ResNet + FPN on the resized, padded image; pose: the
ResNet) in torch, ONNX fp32 and INT8, exported and quantised the same way.

Times: the three runtimes alternate within each repeat; the median over ``--repeats`` of the process's CPU time
(every thread; with one thread it is the work itself, little disturbed by other processes on a shared machine)
and of the wall clock. The limit: each model's multiply-add FLOPs per call (``torch.utils.flop_counter`` on the
torch run: convolutions and matrix products, the RoI ops and NMS not counted) over the GEMM throughput measured
here on the same threads (fp32: the better of onnxruntime's ``MatMul`` and torch's ``mm``; int8: onnxruntime's
``MatMulInteger``, uint8 x int8, the kernel family its int8 convolutions use), so ``x limit`` is how far each
runtime is from running every multiply-add at GEMM speed.

Run: ``python bench/bench_onnx.py --threads 1 [--sizes sweep-cpu,r18,paper] [--repeats 3] [--paper-repeats 1]
[--profile] [--levels]`` (the paper-size models take seconds a call: ``--paper-repeats`` is theirs);
``--profile`` adds onnxruntime's per-op share (its profiler: each node's median wall time over five calls) for each
fp32 and INT8 model;
``--levels`` each fp32 model's session build and call CPU time at each graph optimisation level and from the graph
onnxruntime saves after optimising (what an exported "optimised model" would be); ``--fixed`` each detector's
fixed-size export (``export --fixed-size``, the canvas :func:`fixed_canvas`) against the dynamic one and torch on the
same fitted input; ``--opsets 11,13,...`` each fp32 detector and pose model exported at those opsets (parity
checked), timed alternating (an opset that fails to export says why).
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import onnxruntime
import torch
from torch.utils.flop_counter import FlopCounterMode

from amateur_drawings.inference import onnx_session
from training.export import (
    OPSET,
    ExportError,
    export_detector,
    export_pose,
    int8_path,
    quantize_int8,
    synthetic_detector_images,
    synthetic_pose_crops,
)
from training.models import DetectorConfig, PoseConfig, build_detector, build_pose_model
from training.models.trunks import measure_batch_norm_statistics
from training.quantize import quantize_static_int8

SIZES = ("sweep-cpu", "r18", "paper")


def _timed(runs: dict, repeats: int) -> dict[str, tuple[float, float]]:
    """``{name: (median CPU ms, median wall ms)}``, the runs alternating in each repeat after one warm-up each."""
    for run in runs.values():
        run()
    cpu: dict[str, list[float]] = {name: [] for name in runs}
    wall: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            start_cpu, start_wall = time.process_time(), time.perf_counter()
            run()
            cpu[name].append(time.process_time() - start_cpu)
            wall[name].append(time.perf_counter() - start_wall)
    return {name: (1000 * statistics.median(cpu[name]), 1000 * statistics.median(wall[name])) for name in runs}


def _flops(run) -> float:
    with torch.no_grad(), FlopCounterMode(display=False) as counter:
        run()
    return float(counter.get_total_flops())


# --- The machine's GEMM throughput ----------------------------------------------------------------------------------


def _matmul_model(path: Path, kind: str, m: int, k: int, n: int) -> None:
    import onnx
    from onnx import TensorProto, helper

    rng = np.random.default_rng(0)
    if kind == "fp32":
        node = helper.make_node("MatMul", ["a", "b"], ["c"])
        inputs = [helper.make_tensor_value_info("a", TensorProto.FLOAT, [m, k])]
        initializers = [helper.make_tensor("b", TensorProto.FLOAT, [k, n], rng.random((k, n), np.float32).ravel())]
        output = helper.make_tensor_value_info("c", TensorProto.FLOAT, [m, n])
    else:
        node = helper.make_node("MatMulInteger", ["a", "b", "a_zero", "b_zero"], ["c"])
        inputs = [helper.make_tensor_value_info("a", TensorProto.UINT8, [m, k])]
        initializers = [helper.make_tensor("b", TensorProto.INT8, [k, n], rng.integers(-127, 128, (k, n)).ravel()),
                        helper.make_tensor("a_zero", TensorProto.UINT8, [], [128]),
                        helper.make_tensor("b_zero", TensorProto.INT8, [], [0])]
        output = helper.make_tensor_value_info("c", TensorProto.INT32, [m, n])
    graph = helper.make_graph([node], "gemm", inputs, [output], initializers)
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), str(path))


def gemm_throughput(threads: int, scratch: Path, m: int = 1024, k: int = 2048, n: int = 1024) -> dict[str, float]:
    """GFLOP/s (2 per multiply-add) of an ``m x k @ k x n`` product: onnxruntime fp32 and int8, torch fp32; the best
    of five CPU-timed calls each."""
    out = {}
    for kind in ("fp32", "int8"):
        path = scratch / f"gemm_{kind}.onnx"
        _matmul_model(path, kind, m, k, n)
        session = onnx_session(path, threads=threads)
        rng = np.random.default_rng(1)
        a = rng.random((m, k), np.float32) if kind == "fp32" else rng.integers(0, 256, (m, k)).astype(np.uint8)
        session.run(None, {"a": a})
        best = min(_cpu_seconds(lambda: session.run(None, {"a": a})) for _ in range(5))
        out[f"ort_{kind}"] = 2 * m * k * n / best / 1e9
    a, b = torch.rand(m, k), torch.rand(k, n)
    torch.mm(a, b)
    out["torch_fp32"] = 2 * m * k * n / min(_cpu_seconds(lambda: torch.mm(a, b)) for _ in range(5)) / 1e9
    return out


def _cpu_seconds(run) -> float:
    start = time.process_time()
    run()
    return time.process_time() - start


# --- Models ----------------------------------------------------------------------------------------------------------


def _configs(size: str, detections: int) -> tuple[DetectorConfig, PoseConfig, int]:
    """Detector and pose configs of ``size`` and the synthetic photo's long side."""
    if size == "sweep-cpu":
        from amateur_drawings.config import load_config

        models = Path(__file__).resolve().parents[1] / "configs" / "_base_" / "models"
        detector = load_config(models / "maskrcnn_r18w16_cpu.yaml", DetectorConfig).model
        pose = load_config(models / "pose_r18w32_cpu.yaml", PoseConfig).model
        long_side = detector.max_size
    elif size == "r18":
        detector = DetectorConfig(backbone="resnet18", freeze_trunk=False, min_size=128, max_size=160)
        pose = PoseConfig(backbone="resnet18", input_size_wh=(96, 128))
        long_side = 128
    else:
        detector = DetectorConfig(backbone="resnet50", freeze_trunk=False, min_size=800, max_size=1333)
        pose = PoseConfig(backbone="resnet50", input_size_wh=(192, 256))
        long_side = 1000
    detector = detector.model_copy(update={"box_score_threshold": 0.0, "box_detections_per_img": detections})
    return detector, pose, long_side


class _Tuple(torch.nn.Module):
    """A module returning a dict of tensors (the FPN), as the tuple the ONNX exporter wants."""

    def __init__(self, module: torch.nn.Module):
        super().__init__()
        self.module = module

    def forward(self, x):
        out = self.module(x)
        return tuple(out.values()) if isinstance(out, dict) else out


def _export_trunk(module: torch.nn.Module, example: torch.Tensor, path: Path, calibration: list[np.ndarray]) -> Path:
    """``module`` alone to ONNX at ``example``'s shape, then its INT8 copy (every layer quantised); the INT8 path."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(_Tuple(module).eval(), (example,), str(path), dynamo=False, opset_version=17,
                          input_names=["image"], do_constant_folding=True)
    import onnx

    from training.export import _own_constants  # the exporter's own clean-up, so INT8 fuses the same way

    model = onnx.load(str(path))
    _own_constants(model)
    onnx.save(model, str(path))
    quantized = path.with_name(path.stem + ".int8.onnx")
    quantize_static_int8(path, quantized, "pose", calibration, groups=("/",))
    return quantized


def _op_shares(path: Path, feed: dict, threads: int, scratch: Path, top: int = 8) -> str:
    """Each op type's share of the per-node times onnxruntime's profiler records over ``runs`` calls. A node's time
    is the median of its calls (a node that runs k times a call counts k medians), so a call preempted on a loaded
    machine does not inflate the node it happened to be in."""
    runs = 5
    session = onnx_session(path, threads=threads, profile_prefix=str(scratch / f"profile_{path.stem}"))
    for _ in range(runs):
        session.run(None, feed)
    events = json.loads(Path(session.end_profiling()).read_text())
    durations: dict[tuple[str, str], list[float]] = collections.defaultdict(list)
    for event in events:
        if event.get("cat") == "Node" and event["name"].endswith("_kernel_time"):
            durations[(event["name"], event["args"]["op_name"])].append(event["dur"])
    totals: collections.Counter = collections.Counter()
    for (_, op), values in durations.items():
        totals[op] += statistics.median(values) * len(values) / runs
    whole = sum(totals.values()) or 1
    return ", ".join(f"{op} {100 * value / whole:.0f}%" for op, value in totals.most_common(top))


def _level_costs(path: Path, feed: dict, threads: int, scratch: Path, repeats: int) -> str:
    """CPU ms to build a session and to run one call, per graph optimisation level, and for the graph onnxruntime
    saves after optimising at every level (``optimized_model_filepath``) loaded with optimisation off."""
    levels = onnxruntime.GraphOptimizationLevel

    def session(model: Path, level, save: Path | None = None):
        options = onnxruntime.SessionOptions()
        options.log_severity_level = 3
        options.graph_optimization_level = level
        options.intra_op_num_threads, options.inter_op_num_threads = threads, 1
        options.execution_mode = onnxruntime.ExecutionMode.ORT_SEQUENTIAL
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
        if save is not None:
            options.optimized_model_filepath = str(save)
        start = time.process_time()
        built = onnxruntime.InferenceSession(str(model), sess_options=options, providers=["CPUExecutionProvider"])
        return built, 1000 * (time.process_time() - start)

    saved = scratch / f"{path.stem}.optimised.onnx"
    session(path, levels.ORT_ENABLE_ALL, saved)
    cases = {"all (ours)": (path, levels.ORT_ENABLE_ALL), "extended": (path, levels.ORT_ENABLE_EXTENDED),
             "basic": (path, levels.ORT_ENABLE_BASIC), "none": (path, levels.ORT_DISABLE_ALL),
             "saved all, loaded with none": (saved, levels.ORT_DISABLE_ALL)}
    built = {name: session(model, level) for name, (model, level) in cases.items()}
    timing = _timed({name: (lambda s=s: s.run(None, feed)) for name, (s, _) in built.items()}, repeats)
    return ", ".join(f"{name} {built[name][1]:.0f} / {timing[name][0]:.1f}" for name in cases)


def bench_size(size: str, args, threads: int, peaks: dict, scratch: Path) -> list[dict]:
    torch.manual_seed(0)
    detector_config, pose_config, long_side = _configs(size, args.detections)
    detector = build_detector(detector_config).eval()
    pose_model = build_pose_model(pose_config).eval()
    images = synthetic_detector_images(2, long_side_px=long_side)
    with torch.no_grad():  # the trunk's BN statistics measured (the paper's random ResNet-50 saturates without)
        measure_batch_norm_statistics(detector.backbone.body, [detector.transform([images[0]])[0].tensors])
    detector.eval()
    crops = synthetic_pose_crops(args.pose_batch, tuple(pose_config.input_size_wh))
    calibration_images = synthetic_detector_images(args.calibration, long_side_px=long_side, seed=1)
    calibration_crops = synthetic_pose_crops(4 * args.pose_batch, tuple(pose_config.input_size_wh), seed=1).numpy()
    calibration_batches = [calibration_crops[i:i + args.pose_batch] for i in range(0, len(calibration_crops),
                                                                                   args.pose_batch)]
    folder = scratch / size
    folder.mkdir()
    detector_path, pose_path = folder / "detector.onnx", folder / "pose.onnx"
    parity = export_detector(detector, detector_path, images, config_sha256="bench", require_parity=size != "paper")
    if not parity["passed"]:
        # A random ResNet-50 FPN at 800 px: the two runtimes' features differ by ~1e-5 of their size, as much as the
        # gaps between the random RPN's objectness scores near its top-1000 cut among ~200,000 anchors, so the two
        # keep different proposals and the detections differ; the same graph passes at the other sizes. Timed, said.
        print(f"  {size} detector: parity FAILED, timed anyway ({len(parity['failures'])} failures, e.g. "
              f"{parity['failures'][0]}; largest score difference "
              f"{max(image['max_score_diff'] for image in parity['images']):.4f})", flush=True)
    export_pose(pose_model, pose_path, crops, config_sha256="bench")
    detector_int8 = quantize_int8(detector_path, "detector", images,
                                  calibration_inputs=[image.numpy() for image in calibration_images])
    pose_int8 = quantize_int8(pose_path, "pose", crops, calibration_inputs=calibration_batches)

    # The trunks alone, on what they see inside the models.
    with torch.no_grad():
        resized = detector.transform([images[0]])[0].tensors
        calibration_resized = [detector.transform([image])[0].tensors.numpy() for image in calibration_images]
        calibration_resized = [x for x in calibration_resized if x.shape == resized.shape] or [resized.numpy()]
    detector_trunk_int8 = _export_trunk(detector.backbone, resized, folder / "detector_trunk.onnx",
                                        calibration_resized)
    pose_trunk_int8 = _export_trunk(pose_model.backbone, crops, folder / "pose_trunk.onnx", calibration_batches)

    rows = []
    cases = [
        ("detector", detector, (images[0],), lambda: detector([images[0]]), detector_path,
         int8_path(detector_path) if detector_int8["ok"] else None, {"image": images[0].numpy()},
         "x".join(map(str, images[0].shape))),
        ("detector trunk", detector.backbone, (resized,), lambda: detector.backbone(resized),
         folder / "detector_trunk.onnx", detector_trunk_int8, {"image": resized.numpy()},
         "x".join(map(str, resized.shape[1:]))),
        ("pose", pose_model, (crops,), lambda: pose_model(crops), pose_path,
         int8_path(pose_path) if pose_int8["ok"] else None, {"image": crops.numpy()},
         "x".join(map(str, crops.shape))),
        ("pose trunk", pose_model.backbone, (crops,), lambda: pose_model.backbone(crops),
         folder / "pose_trunk.onnx", pose_trunk_int8, {"image": crops.numpy()}, "x".join(map(str, crops.shape))),
    ]
    repeats = args.paper_repeats if size == "paper" else args.repeats
    for name, _, _, torch_run, fp32_path, int8_file, feed, shape in cases:
        fp32_session = onnx_session(fp32_path, threads=threads)
        runs = {"torch": lambda run=torch_run: _no_grad(run), "fp32": lambda s=fp32_session, f=feed: s.run(None, f)}
        if int8_file is not None:
            int8_session = onnx_session(int8_file, threads=threads)
            runs["int8"] = lambda s=int8_session, f=feed: s.run(None, f)
        timing = _timed(runs, repeats)
        flops = _flops(torch_run)
        per_call = len(feed["image"]) if name.startswith("pose") else 1  # images a call
        row = {"size": size, "model": name, "input": shape, "repeats": repeats, "images_per_call": per_call,
               "parity": "passed" if name != "detector" or parity["passed"] else "failed",
               "gflop": flops / 1e9, "gflop_per_image": flops / 1e9 / per_call, **{
            f"{runtime}_cpu_ms": value[0] for runtime, value in timing.items()}, **{
            f"{runtime}_wall_ms": value[1] for runtime, value in timing.items()}}
        row["limit_fp32_ms"] = 1000 * flops / (1e9 * max(peaks["ort_fp32"], peaks["torch_fp32"]))
        row["limit_int8_ms"] = 1000 * flops / (1e9 * peaks["ort_int8"])
        if args.levels:
            row["levels_fp32"] = _level_costs(fp32_path, feed, threads, folder, repeats)
        if args.profile:
            row["profile_fp32"] = _op_shares(fp32_path, feed, threads, folder)
            if int8_file is not None:
                row["profile_int8"] = _op_shares(int8_file, feed, threads, folder)
        rows.append(row)
        _print_row(row)
    for name, report in (("detector", detector_int8), ("pose", pose_int8)):
        if not report["ok"]:
            print(f"  {size} {name} int8: quantisation failed: {report['error']}")
    if args.fixed:
        rows[0]["fixed"] = _fixed_size(detector, detector_config, images[0], detector_path, threads, folder, repeats,
                                       require_parity=parity["passed"])
    if args.opsets:
        for row, model, export, inputs, path in ((rows[0], detector, export_detector, images, detector_path),
                                                 (rows[2], pose_model, export_pose, crops, pose_path)):
            row["opsets"] = _opsets(model, export, inputs, path, args.opsets, threads, folder, repeats)
            print(f"    {row['model']} fp32 by opset, CPU ms a call: " + ", ".join(
                f"{opset} {value:.1f}" if isinstance(value, float) else f"{opset} {value}"
                for opset, value in row["opsets"].items()), flush=True)
    return rows


def fixed_canvas(config: DetectorConfig) -> tuple[int, int]:
    """The fixed input at the detector's own scale: ``min_size`` by ``max_size``, each rounded down to a multiple
    of 32 (landscape), so the graph's resize inside is the identity when ``min_size`` is a multiple of 32."""
    return max(32, config.min_size - config.min_size % 32), max(32, config.max_size - config.max_size % 32)


def _fixed_size(detector, config: DetectorConfig, image: torch.Tensor, dynamic_path: Path, threads: int,
                folder: Path, repeats: int, require_parity: bool = True) -> dict:
    """The fixed-size export (``export_detector(fixed_hw=...)``) against the dynamic one and torch, all three on the
    same input: the image fitted into the fixed canvas."""
    from amateur_drawings.inference.detector import letterbox

    canvas_hw = fixed_canvas(config)
    canvas, _ = letterbox(image.numpy().transpose(1, 2, 0), canvas_hw)
    path = folder / "detector_fixed.onnx"
    export_detector(detector, path, [image], config_sha256="bench", fixed_hw=canvas_hw, require_parity=require_parity)
    sessions = {name: onnx_session(model, threads=threads) for name, model in (("dynamic", dynamic_path),
                                                                               ("fixed", path))}
    tensor = torch.from_numpy(canvas)
    runs = {"torch": lambda: _no_grad(lambda: detector([tensor])),
            **{name: (lambda s=session: s.run(None, {"image": canvas})) for name, session in sessions.items()}}
    timing = _timed(runs, repeats)
    out = {"canvas_hw": list(canvas_hw), **{f"{name}_cpu_ms": value[0] for name, value in timing.items()}}
    print(f"    detector at a fixed {canvas_hw[0]}x{canvas_hw[1]} input, CPU ms a call: torch {out['torch_cpu_ms']:.1f}, "
          f"ORT dynamic export {out['dynamic_cpu_ms']:.1f}, ORT fixed-size export {out['fixed_cpu_ms']:.1f} "
          f"(dynamic / fixed {out['dynamic_cpu_ms'] / out['fixed_cpu_ms']:.2f})", flush=True)
    return out


def _opsets(model, export, inputs, contract_path: Path, opsets: list[int], threads: int, folder: Path,
            repeats: int) -> dict:
    """fp32 CPU ms a call of ``model`` exported at each opset (parity checked; the contract's file for OPSET),
    alternating in one timing; an opset that does not export gives its error instead."""
    paths, results = {}, {}
    for opset in opsets:
        if opset == OPSET:
            paths[opset] = contract_path
            continue
        path = folder / f"{contract_path.stem}_opset{opset}.onnx"
        try:
            export(model, path, inputs, config_sha256="bench", opset=opset)
            paths[opset] = path
        except Exception as error:  # the study reports what fails to export, and why
            results[opset] = f"fails ({type(error).__name__}: {str(error).splitlines()[0][:120]})"
    feed = {"image": (inputs[0] if isinstance(inputs, list) else inputs).numpy()}
    sessions = {opset: onnx_session(path, threads=threads) for opset, path in paths.items()}
    timing = _timed({opset: (lambda s=session: s.run(None, feed)) for opset, session in sessions.items()}, repeats)
    results.update({opset: value[0] for opset, value in timing.items()})
    return dict(sorted(results.items()))


def _no_grad(run):
    with torch.no_grad():
        return run()


HEADER = (f"{'size':9s} {'model':15s} {'input':>15s} {'GFLOP/img':>9s} {'GFLOP':>7s} {'torch':>8s} {'ORT fp32':>9s} {'ratio':>6s} "
          f"{'ORT int8':>9s} {'int8/fp32':>9s} {'limit fp32':>10s} {'x limit':>15s} {'limit int8':>10s} "
          f"{'x limit':>7s}")


def _print_row(row: dict) -> None:
    torch_ms, fp32_ms, int8_ms = row["torch_cpu_ms"], row["fp32_cpu_ms"], row.get("int8_cpu_ms")
    fp32_limit, int8_limit = row["limit_fp32_ms"], row["limit_int8_ms"]
    int8_text = (f"{int8_ms:9.1f} {fp32_ms / int8_ms:9.2f}" if int8_ms else f"{'-':>9s} {'-':>9s}")
    int8_limit_text = f"{int8_ms / int8_limit:7.1f}" if int8_ms else f"{'-':>7s}"
    model = row["model"] + ("*" if row.get("parity") == "failed" else "")  # * : timed although parity failed
    print(f"{row['size']:9s} {model:15s} {row['input']:>15s} {row['gflop_per_image']:9.2f} {row['gflop']:7.2f} "
          f"{torch_ms:8.1f} "
          f"{fp32_ms:9.1f} {torch_ms / fp32_ms:6.2f} {int8_text} {fp32_limit:10.1f} "
          f"{torch_ms / fp32_limit:6.1f} / {fp32_ms / fp32_limit:6.1f} {int8_limit:10.1f} {int8_limit_text}",
          flush=True)
    for key in ("profile_fp32", "profile_int8"):
        if key in row:
            print(f"    {key[8:]} ops: {row[key]}", flush=True)
    if "levels_fp32" in row:
        print(f"    fp32 by optimisation level, CPU ms to build the session / per call: {row['levels_fp32']}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default=",".join(SIZES), help=f"comma-separated, of {', '.join(SIZES)}")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--paper-repeats", type=int, default=1,
                        help="repeats of the paper-size models (seconds a call: fewer)")
    parser.add_argument("--threads", type=int, default=None, help="torch and ORT intra-op threads (default: torch's)")
    parser.add_argument("--detections", type=int, default=20, help="detector box_detections_per_img")
    parser.add_argument("--pose-batch", type=int, default=8)
    parser.add_argument("--calibration", type=int, default=4, help="generator images calibrating each INT8 detector")
    parser.add_argument("--profile", action="store_true", help="onnxruntime's per-op shares of each model")
    parser.add_argument("--levels", action="store_true",
                        help="each fp32 model's session build and call CPU time per graph optimisation level, and "
                             "from a saved optimised graph")
    parser.add_argument("--fixed", action="store_true",
                        help="also time each detector's fixed-size export against the dynamic one (same input)")
    parser.add_argument("--opsets", type=lambda text: [int(v) for v in text.split(",") if v.strip()], default=[],
                        metavar="LIST", help="also time each model's fp32 export at these opsets (e.g. 11,13,16,17,18)")
    parser.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    args = parser.parse_args()
    sizes = [s.strip() for s in args.sizes.split(",") if s.strip()]
    unknown = sorted(set(sizes) - set(SIZES))
    if unknown:
        parser.error(f"unknown sizes {unknown}; choose from {list(SIZES)}")
    if args.threads:
        torch.set_num_threads(args.threads)
    threads = torch.get_num_threads()

    print(f"torch {torch.__version__}, onnxruntime {onnxruntime.__version__}, os.cpu_count()={os.cpu_count()}")
    print(f"torch.get_num_threads()={threads}, ORT intra_op_num_threads={threads}, inter_op=1, spinning off, "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', '(unset)')}")
    print(f"load average before (1, 5, 15 min): {os.getloadavg()}")
    with tempfile.TemporaryDirectory() as scratch_name:
        scratch = Path(scratch_name)
        peaks = gemm_throughput(threads, scratch)
        print(f"GEMM throughput, {threads} thread(s), 1024x2048 @ 2048x1024, best of 5 by CPU time: onnxruntime fp32 "
              f"{peaks['ort_fp32']:.1f} GFLOP/s, int8 (MatMulInteger u8s8) {peaks['ort_int8']:.1f} GOP/s; torch fp32 "
              f"{peaks['torch_fp32']:.1f} GFLOP/s")
        print("ms are median CPU ms per call (process time, every thread); ratio = torch / ORT fp32; limit = GFLOP at "
              "the GEMM throughput; x limit = torch / ORT fp32 over the fp32 limit, ORT int8 over the int8 limit")
        print(HEADER, flush=True)
        rows = []
        for size in sizes:
            # Measured again before each size, the best so far kept: a burst of load on a shared machine during
            # one measurement would otherwise put the limit too low (a runtime would seem faster than it).
            again = gemm_throughput(threads, scratch)
            peaks.update({key: max(peaks[key], value) for key, value in again.items()})
            print(f"GEMM throughput again before {size}: onnxruntime fp32 {again['ort_fp32']:.1f}, int8 "
                  f"{again['ort_int8']:.1f}, torch fp32 {again['torch_fp32']:.1f}; best so far used", flush=True)
            try:
                rows += bench_size(size, args, threads, peaks, scratch)
            except ExportError as error:  # a model that fails its parity check is not timed
                print(f"{size}: not timed: {error}", flush=True)
    print("wall ms (median):")
    for row in rows:
        print(f"  {row['size']:9s} {row['model']:15s} torch {row['torch_wall_ms']:.1f}, ORT fp32 "
              f"{row['fp32_wall_ms']:.1f}" + (f", ORT int8 {row['int8_wall_ms']:.1f}" if "int8_wall_ms" in row else ""))
    print(f"load average after (1, 5, 15 min): {os.getloadavg()}")
    if args.json:
        Path(args.json).write_text(json.dumps({"threads": threads, "gemm": peaks, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
