"""``amateur-drawings models build OUT_DIR``: the default detector and pose models (issue 11, item 3).

One resumable job of named steps, each skipping finished work (recorded in ``OUT_DIR/build.json``):

1. ``data``: the synthetic generator's default (calibrated) drawings, with its own per-image resume
   (:func:`amateur_drawings.synth.write_dataset`), into ``OUT_DIR/work/data_<generator config hash>``;
2. ``splits``: one validation set and one training set of every other image (``OUT_DIR/work/splits``);
3. ``detector`` and ``pose``: one ordinary training run each (:func:`training.trainer.train`, which resumes from its
   ``latest.pth``) in ``OUT_DIR/work/<task>``, by a train config plus the recipe's overrides;
4. ``export``: ``OUT_DIR/detector.onnx`` and ``OUT_DIR/pose.onnx`` from each run's ``best.pth``, with their parity
   files (:func:`training.export.export_checkpoint`);
5. ``eval real`` (optional, ``evaluate_sample_characters``): the two models scored on the shipped real characters,
   into ``OUT_DIR/eval_real``, by the ``evaluate`` function the caller passes (the CLI passes
   :func:`eval.real.evaluate_real`: ``training`` never imports ``eval``).

A step is redone when what it was made from changed (the config section it reads, or the files it read). The
recipe (data size and resolution, model resolution, schedule) lives in ``configs/models_build/default.yaml``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from pathlib import Path
from typing import Callable, Literal

from pydantic import Field, model_validator

from amateur_drawings.config import ResolvedConfig, StrictModel, dump_resolved, load_config
from amateur_drawings.config.shipped import shipped_config
from amateur_drawings.errors import ConfigError
from amateur_drawings.util.fileio import atomic_write_json, read_json_file
from amateur_drawings.util.progress import progress_bar

logger = logging.getLogger(__name__)

RECORD_FILE = "build.json"
DETECTOR_FILE, POSE_FILE = "detector.onnx", "pose.onnx"
from training import TASKS  # noqa: E402  (the one list of tasks)
from training.sweep_layout import RunLayout  # noqa: E402  (the one owner of a run folder's file names)

#: CPU seconds per unit of each step, measured on the shared 2-core machine (issue 20: load 19-21, one process per
#: core; an idle machine is faster): a synthetic photo at a 384 px long side (``generate_sample``, in process: 0.092 s);
#: a detector iteration of batch 4 at a 288 px long side (0.70 s: 115 s for the first 166 of the short recipe); a pose
#: iteration of batch 16 at 96 x 128 (0.37 s: 108 s for 295). The progress line weighs each step by these, scaled by
#: the recipe (pixels and batch), so its share and ETA follow the work, not the step count.
DATA_CPU_S_PER_IMAGE_384 = 0.1
DETECTOR_CPU_S_PER_ITERATION_288 = 0.7
POSE_CPU_S_PER_ITERATION_96X128 = 0.37
EXPORT_CPU_S, EVAL_REAL_CPU_S = 10.0, 30.0

#: ``evaluate(character_dirs, detector_onnx, pose_onnx, out_dir) -> summary dict`` (:func:`eval.real.evaluate_real`).
Evaluate = Callable[[list[Path], Path, Path, Path], dict]
DEFAULT_CONFIG = shipped_config("models_build/default.yaml")  # found through the installed package


class BuildDataConfig(StrictModel):
    num_images: int = Field(600, ge=4)
    val_images: int = Field(40, ge=2)
    seed: int = 0
    workers: int = Field(2, ge=1)
    #: Partial :class:`amateur_drawings.synth.SynthConfig` on top of the generator's default (e.g. the photo size).
    synth: dict = {}
    #: Also write the "user-accepted" noisy labels (not used for training here).
    noisy: bool = False

    @model_validator(mode="after")
    def _checked(self) -> "BuildDataConfig":
        from amateur_drawings.synth import SynthConfig

        if self.val_images >= self.num_images:
            raise ValueError(f"val_images ({self.val_images}) must be below num_images ({self.num_images})")
        SynthConfig.model_validate(self.synth)  # a typo or a bad value in data.synth fails at load time
        return self

    def synth_config(self):
        from amateur_drawings.synth import SynthConfig

        return SynthConfig.model_validate(self.synth)


class BuildTaskConfig(StrictModel):
    #: A train config (configs/train/*.yaml); the build sets its data paths, device and these overrides.
    config: str
    overrides: tuple[str, ...] = ()


class ModelsBuildConfig(StrictModel):
    data: BuildDataConfig = BuildDataConfig()
    detector: BuildTaskConfig
    pose: BuildTaskConfig
    #: "auto" (cuda when available), "cpu" or "cuda".
    device: Literal["auto", "cpu", "cuda"] = "auto"
    #: Torch threads on CPU (None: the train config's).
    threads: int | None = Field(None, ge=1)
    #: Train the detector and the pose model at the same time, in two processes (two cores; on one GPU too).
    parallel_training: bool = True
    #: Score the built models on the shipped real characters (eval real) as the last step.
    evaluate_sample_characters: bool = True


def _digest(value) -> str:
    return hashlib.sha256(json.dumps(value, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _content(path: Path) -> str:
    """What a step was made from, by content (files are rewritten with the same bytes on a resumed run)."""
    from training.weights import file_sha256

    return file_sha256(path)


class _Record:
    """``build.json``: per step, the digest of what it was made from."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.steps = read_json_file(path, "models build record", ConfigError).get("steps", {})
        except (ConfigError, AttributeError):  # none yet, or damaged: every step runs again
            self.steps = {}

    def done(self, step: str, inputs) -> bool:
        return self.steps.get(step, {}).get("inputs") == _digest(inputs)

    def finish(self, step: str, inputs, **info) -> None:
        self.steps[step] = {"inputs": _digest(inputs), **info}
        atomic_write_json(self.path, {"steps": self.steps}, indent=1)


def _data_step(config: ModelsBuildConfig, work: Path, progress: bool) -> Path:
    from amateur_drawings.synth import write_dataset

    synth_config = config.data.synth_config()
    # One folder per generator config: a changed default (or data.synth) makes new data, never mixes the two.
    folder = work / f"data_{synth_config.config_hash()[:12]}"
    return write_dataset(folder, config.data.num_images, seed=config.data.seed, workers=config.data.workers,
                         config=synth_config, noisy=config.data.noisy, progress=progress)


def _splits_step(config: ModelsBuildConfig, annotations: Path, work: Path) -> Path:
    from amateur_drawings.coco import load_coco
    from amateur_drawings.dataset_tools.splits import SplitConfig, make_splits, write_splits

    ids = load_coco(annotations).image_ids
    pool = len(ids) - config.data.val_images
    split_config = SplitConfig(val_size=config.data.val_images, pool_size=pool, train_sizes=(pool,),
                               seed=config.data.seed)
    write_splits(make_splits(ids, split_config), work / "splits", source=str(annotations))
    return work / "splits"


def train_overrides(config: ModelsBuildConfig, task: str, annotations: Path, splits_dir: Path) -> list[str]:
    images_dir = annotations.parent / "images"
    overrides = [f"data.annotations={annotations}", f"data.images_dir={images_dir}", f"data.splits_dir={splits_dir}",
                 f"data.train_size={config.data.num_images - config.data.val_images}",
                 f"device={config.device}", *getattr(config, task).overrides]
    if config.threads is not None:
        overrides.append(f"threads={config.threads}")
    return overrides


def _train_config(config: ModelsBuildConfig, task: str, overrides: list[str]):
    from training.config import TrainConfig
    from training.sweep import resolve_config_path

    resolved = load_config(resolve_config_path(getattr(config, task).config), TrainConfig, overrides)
    if resolved.model.task.name != task:
        raise ConfigError(f"models build: {task}.config is a {resolved.model.task.name} config")
    return resolved


def step_costs(config: "ModelsBuildConfig", tasks: dict) -> dict[str, float]:
    """Estimated seconds of one core's work per step (see :data:`DATA_CPU_S_PER_IMAGE_384`); ``tasks``: the resolved
    train config of each task. With parallel training the two trainings share one "training" entry (the longer)."""
    long_side = int(config.data.synth.get("photo", {}).get("image_long_side_px", 512))
    costs = {"data": config.data.num_images * DATA_CPU_S_PER_IMAGE_384 * (long_side / 384) ** 2 / config.data.workers,
             "splits": 1.0}
    detector, pose = tasks["detector"].model, tasks["pose"].model
    size = detector.task.model.max_size or 288
    train = {"detector": (detector.schedule.max_iterations or 0) * DETECTOR_CPU_S_PER_ITERATION_288
             * (size / 288) ** 2 * detector.data.batch_size / 4 * detector.data.accumulation_steps,
             "pose": (pose.schedule.max_iterations or 0) * POSE_CPU_S_PER_ITERATION_96X128
             * (pose.task.model.input_size_wh[0] * pose.task.model.input_size_wh[1] / (96 * 128))
             * pose.data.batch_size / 16 * pose.data.accumulation_steps}
    costs.update(train if not config.parallel_training else {"training": max(train.values())})
    costs.update(export=EXPORT_CPU_S, **({"eval real": EVAL_REAL_CPU_S} if config.evaluate_sample_characters else {}))
    return costs


def _die_with_parent(parent_pid: int) -> None:
    """Initializer of a spawned trainer: it stops when the build's process is gone, whichever way it went (``kill
    PID``, ``kill -9``, a crash), instead of training on as an orphan. On Linux the kernel sends it SIGTERM
    (``PR_SET_PDEATHSIG``); everywhere a watchdog thread checks once a second that its parent is still the build."""
    import signal
    import sys
    import threading

    if os.getppid() != parent_pid:  # the build died before this process got here
        os._exit(1)
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="models-build-parent-watch", daemon=True).start()


def _train_job(task_config: str, overrides: list[str], work_dir: str, progress: bool):
    """One training run (in this process or a spawned one); returns its result and wall seconds."""
    from training.config import TrainConfig
    from training.sweep import resolve_config_path
    from training.tasks import build_task
    from training.trainer import train

    start = time.perf_counter()
    resolved = load_config(resolve_config_path(task_config), TrainConfig, overrides)
    result = train(build_task(resolved.model), resolved.model, work_dir, resolved=resolved,
                   progress=progress)
    return result, time.perf_counter() - start


def _train_all(jobs: dict[str, tuple], parallel: bool, progress: bool) -> dict[str, tuple]:
    """Train every job; with ``parallel`` the others run in spawned processes beside the first (each trainer is
    single-threaded on CPU, so two of them fill two cores)."""
    if not parallel or len(jobs) < 2:
        return {task: _train_job(*job, progress) for task, job in jobs.items()}
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    tasks = list(jobs)
    with ProcessPoolExecutor(max_workers=len(tasks) - 1, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_die_with_parent, initargs=(os.getpid(),)) as pool:
        futures = {task: pool.submit(_train_job, *jobs[task], progress) for task in tasks[1:]}
        results = {tasks[0]: _train_job(*jobs[tasks[0]], progress)}
        results.update({task: future.result() for task, future in futures.items()})
    return {task: results[task] for task in tasks}


def build_models(resolved: ResolvedConfig[ModelsBuildConfig], out_dir: str | os.PathLike,
                 progress: bool = True, evaluate: Evaluate | None = None) -> dict:
    """Run every step not done yet; returns ``{"detector", "pose"}`` ONNX paths, per-step seconds and the eval
    (the ``eval real`` step runs when the config asks for it and ``evaluate`` is given)."""
    from training.export import export_checkpoint

    began = time.perf_counter()
    config, out = resolved.model, Path(out_dir)
    if config.device == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise ConfigError("models build: device cuda, but torch sees no CUDA device here (use --device cpu or auto)")
    work = out / "work"
    work.mkdir(parents=True, exist_ok=True)
    dump_resolved(resolved, out)
    record = _Record(out / RECORD_FILE)
    timings: dict[str, float] = {}
    evaluating = config.evaluate_sample_characters and evaluate is not None
    placeholder = work / "data" / "annotations.json"  # the costs read the recipe only, not the data
    costs = step_costs(config, {task: _train_config(config, task, train_overrides(config, task, placeholder,
                                                                                   work / "splits"))
                                for task in TASKS})
    if not evaluating:
        costs.pop("eval real", None)
    # The line counts estimated seconds of work (step_costs), so its share and ETA follow the work, not the steps.
    bar = progress_bar(total=max(1, round(sum(costs.values()))), desc="models build", unit="s of work",
                       disable=not progress)

    def finished(step: str, start: float, cost_key: str | None = None) -> None:
        timings[step] = round(time.perf_counter() - start, 1)
        bar.set_postfix_str(f"{step} {timings[step]:.0f} s")
        bar.update(round(costs.get(cost_key or step, 0.0)))

    start = time.perf_counter()
    annotations = _data_step(config, work, progress)
    finished("data", start)

    start = time.perf_counter()
    splits_inputs = {"annotations": _content(annotations), "data": config.data.model_dump()}
    splits_dir = work / "splits"
    if not record.done("splits", splits_inputs) or not (splits_dir / "index.json").is_file():
        splits_dir = _splits_step(config, annotations, work)
        record.finish("splits", splits_inputs)
    finished("splits", start)

    checkpoints, pending = {}, {}
    for task in TASKS:
        start = time.perf_counter()
        task_config = getattr(config, task).config
        overrides = train_overrides(config, task, annotations, splits_dir)
        resolved_task = _train_config(config, task, overrides)
        run_dir = work / task
        files = RunLayout(run_dir)
        checkpoints[task] = files.best
        inputs = {"config_sha256": resolved_task.sha256, "splits": _content(splits_dir / "index.json")}
        if record.done(task, inputs) and files.results.is_file():
            finished(task, start)
            continue
        if not record.done(f"{task} started", inputs) and files.checkpoint.exists():
            # Another recipe's half-done run: start over rather than resume it.
            for path in (files.checkpoint, files.best, files.results, files.metrics, files.train_log_jsonl,
                         files.train_log_csv):
                path.unlink(missing_ok=True)
        record.finish(f"{task} started", inputs)
        pending[task] = ((task_config, overrides, str(run_dir)), inputs)
    for task, (result, seconds) in _train_all({t: job for t, (job, _) in pending.items()},
                                              config.parallel_training, progress).items():
        record.finish(task, pending[task][1], best_metric=result.best_metric, best_iteration=result.best_iteration,
                      iterations=result.iteration, status=result.status, seconds=round(seconds, 1))
        timings[task] = round(seconds, 1)
        if not config.parallel_training:
            bar.update(round(costs[task]))
    if config.parallel_training:
        bar.update(round(costs["training"]))

    start = time.perf_counter()
    models = {"detector": out / DETECTOR_FILE, "pose": out / POSE_FILE}
    for task, target in models.items():
        inputs = {"checkpoint": _content(checkpoints[task])}
        if not (record.done(f"export {task}", inputs) and target.is_file()):
            report = export_checkpoint(checkpoints[task], target)
            record.finish(f"export {task}", inputs, parity=bool(report.get("passed", True)))
    finished("export", start)

    evaluation = None
    if evaluating:
        from amateur_drawings.sample_data import sample_characters

        start = time.perf_counter()
        eval_dir = out / "eval_real"
        inputs = {name: _content(path) for name, path in models.items()}
        if record.done("eval real", inputs) and (eval_dir / "summary.json").is_file():
            evaluation = read_json_file(eval_dir / "summary.json", "eval real summary", ConfigError)
        else:
            evaluation = evaluate(list(sample_characters().values()), models["detector"], models["pose"], eval_dir)
            record.finish("eval real", inputs)
        finished("eval real", start)
    bar.close()
    return {"models": models, "timings_s": timings, "total_s": round(time.perf_counter() - began, 1),
            "eval_real": evaluation, "record": out / RECORD_FILE}


def build_models_file(config_path: str | os.PathLike | None, out_dir: str | os.PathLike,
                      overrides: tuple[str, ...] | list[str] = (), progress: bool = True,
                      evaluate: Evaluate | None = None) -> dict:
    path = Path(config_path) if config_path is not None else DEFAULT_CONFIG
    return build_models(load_config(path, ModelsBuildConfig, overrides), out_dir, progress=progress,
                        evaluate=evaluate)

