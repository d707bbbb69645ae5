"""The quickstart after its data steps: small sweep -> success evaluation -> tables -> ONNX export -> animations ->
report. The command line is the one place that composes the packages, so this lives beside it (the core never
imports ``training`` or ``eval``).

Every step reuses finished work: the sweep skips finished runs, the success evaluation skips runs whose inputs
have not changed, the export and the animations are redone only when what they were made from changed (recorded
in ``chain.json``).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.util.fileio import atomic_write_json, read_json_file
from amateur_drawings.dataset_tools.quickstart import ChainConfig, QuickstartResult
from amateur_drawings.sample_data import sample_characters

log = logging.getLogger(__name__)
RECORD_FILE = "chain.json"


@dataclass
class ChainResult:
    sweep_dir: Path
    report_html: Path
    report_markdown: Path
    models: dict[str, Path] = field(default_factory=dict)
    animations: list[dict] = field(default_factory=list)
    timings_s: dict[str, float] = field(default_factory=dict)


def _stamp(path: Path) -> dict:
    stat = path.stat()
    return {"path": str(path), "size": stat.st_size, "mtime_ns": stat.st_mtime_ns}


def run_chain(data: QuickstartResult, chain: ChainConfig, workers: int, progress: bool = True) -> ChainResult:
    from eval.report import build_report
    from eval.success.sweep import evaluate_sweep
    from eval.tables import write_tables
    from training.sweep import resolve_config_path, run_sweep_file

    out = data.out_dir
    sweep_dir = out / "sweep"
    record_path = out / RECORD_FILE
    try:
        record = read_json_file(record_path, "quickstart chain record")
    except AmateurDrawingsError:  # none yet, or damaged: every step runs again
        record = {}
    timings: dict[str, float] = {}

    def timed(name: str, start: float) -> None:
        timings[name] = round(time.perf_counter() - start, 2)
        print(f"[quickstart] {name}: {timings[name]:.1f} s", flush=True)

    start = time.perf_counter()
    overrides = [f"annotations={data.annotations}", f"images_dir={data.images_dir}",
                 f"splits_dir={data.splits_index.parent}", *chain.sweep_overrides]
    sweep_config = resolve_config_path(chain.sweep_config)
    if not sweep_config.is_file():
        raise AmateurDrawingsError(f"chain.sweep_config: {chain.sweep_config} not found (from {Path.cwd()})")
    run_sweep_file(sweep_config, sweep_dir, overrides, progress=progress)
    timed("sweep", start)

    start = time.perf_counter()
    evaluate_sweep(sweep_dir, workers=workers)
    write_tables(sweep_dir)
    timed("success evaluation and tables", start)

    start = time.perf_counter()
    models, record["export"] = _export(sweep_dir, out / "models", record.get("export", {}))
    atomic_write_json(record_path, record, indent=1)
    timed("ONNX export", start)

    start = time.perf_counter()
    animations, record["animations"] = _animate(data, chain, models, out / "animations", record.get("animations", {}))
    atomic_write_json(record_path, record, indent=1)
    timed("animations", start)

    start = time.perf_counter()
    real, record["eval_real"] = _eval_real(models, out / "eval_real", record.get("eval_real", {}))
    atomic_write_json(record_path, record, indent=1)
    timed("eval real", start)

    start = time.perf_counter()
    preamble = _preamble(data, models, record["export"], animations) + _real_section(real, out)
    paths = build_report(sweep_dir, out / "report.html", preamble_markdown=preamble)
    timed("report", start)
    return ChainResult(sweep_dir, paths["html"], paths["markdown"], models, animations, timings)


def _export(sweep_dir: Path, models_dir: Path, previous: dict) -> tuple[dict[str, Path], dict]:
    from training.export import export_checkpoint
    from training.sweep import best_checkpoints

    best = best_checkpoints(sweep_dir)
    models, done = {}, {}
    for task in ("detector", "pose"):
        if task not in best:
            log.warning("%s: no finished %s run to export", sweep_dir, task)
            continue
        chosen = best[task]
        target = models_dir / f"{task}.onnx"
        source = {"checkpoint": _stamp(chosen.checkpoint), "train_size": chosen.size, "seed": chosen.seed,
                  "metric": chosen.metric, "value": chosen.value}
        if previous.get(task, {}).get("source") != source or not target.is_file():
            report = export_checkpoint(chosen.checkpoint, target)
            done[task] = {"source": source, "onnx": str(target), "parity": report.get("passed", True)}
        else:
            done[task] = previous[task]
        models[task] = target
    return models, done


def _animate(data: QuickstartResult, chain: ChainConfig, models: dict[str, Path], out_dir: Path,
             previous: dict) -> tuple[list[dict], dict]:
    from amateur_drawings.animate import animate_character, animate_character_folder, animate_photo, \
        character_from_coco
    from amateur_drawings.coco import load_coco
    from amateur_drawings.dataset_tools.splits import load_split

    out_dir.mkdir(parents=True, exist_ok=True)
    options = {"max_frames": chain.max_frames}
    jobs: list[tuple[str, dict, object]] = []
    dataset = load_coco(data.annotations)
    val = load_split(data.splits_index.parent / "val.json", dataset.image_ids)
    # Photos of one drawn figure first (in the split's order): the photo path animates the detector's best box, and
    # on a page of several figures a small model's box can take in two of them.
    single_first = sorted(val.image_ids, key=lambda image_id: len(dataset.annotations_for(image_id)) != 1)
    for image_id in single_first[:chain.num_photos]:
        photo = data.images_dir / dataset.image(image_id).file_name
        name = f"photo_{image_id}"
        inputs = {"photo": _stamp(photo), "models": {t: _stamp(p) for t, p in models.items()}}

        def photo_job(photo=photo, name=name):
            gif = out_dir / f"{name}.gif"
            if "detector" not in models or "pose" not in models:
                raise AmateurDrawingsError("no exported models to animate the photo with")
            result = animate_photo(photo, models["detector"], models["pose"], chain.motion, [gif],
                                   save_character_dir=out_dir / f"{name}_character", **options)
            return {"gif": str(gif), "source": "photo through the exported ONNX models", **result.summary()}

        def truth_job(image_id=image_id, name=name):
            # The same drawing rigged from its exact annotation: what the models' version should look like.
            gif = out_dir / f"{name}_ground_truth.gif"
            annotation = dataset.annotations_for(image_id)[0]
            character = character_from_coco(dataset, annotation.id, data.images_dir)
            result = animate_character(character, chain.motion, [gif], **options)
            return {"gif": str(gif), "source": "the same drawing from its ground-truth annotation", **result.summary()}

        jobs.append((name, inputs, photo_job))
        jobs.append((f"{name}_ground_truth", {"photo": _stamp(photo)}, truth_job))
    shipped = sample_characters()
    for character_name in chain.characters:
        folder = shipped.get(character_name)
        if folder is None:
            log.warning("no sample character %s (shipped: %s); skipped", character_name, ", ".join(shipped))
            continue
        inputs = {"character": str(folder), "files": [_stamp(p) for p in sorted(folder.iterdir()) if p.is_file()]}

        def folder_job(folder=folder, character_name=character_name):
            gif = out_dir / f"{character_name}.gif"
            result = animate_character_folder(folder, chain.motion, [gif], **options)
            return {"gif": str(gif), "source": f"character folder {folder}", **result.summary()}

        jobs.append((character_name, inputs, folder_job))
    animations, done = [], {}
    for name, inputs, job in jobs:
        wanted = {**inputs, "motion": chain.motion, "max_frames": chain.max_frames}
        kept = previous.get(name)
        if kept and kept.get("inputs") == wanted and (kept["result"].get("error") or
                                                      Path(kept["result"]["gif"]).is_file()):
            result = kept["result"]
        else:
            try:
                result = job()
            except AmateurDrawingsError as error:  # e.g. models too weak to find a usable figure: reported
                result = {"error": str(error).splitlines()[0]}
                log.warning("animation %s failed: %s", name, result["error"])
        done[name] = {"inputs": wanted, "result": result}
        animations.append({"name": name, **result})
    return animations, done


def _eval_real(models: dict[str, Path], out_dir: Path, previous: dict) -> tuple[dict | None, dict]:
    """``eval real`` of the exported models on the shipped real characters, redone when a model or a character
    changed; None when a model is missing."""
    from eval.real import evaluate_real

    if "detector" not in models or "pose" not in models:
        return None, {}
    folders = list(sample_characters().values())
    inputs = {"models": {t: _stamp(p) for t, p in models.items()},
              "characters": [_stamp(p) for folder in folders for p in sorted(folder.iterdir()) if p.is_file()]}
    summary_path = out_dir / "summary.json"
    if previous.get("inputs") == inputs and summary_path.is_file():
        return read_json_file(summary_path, "eval real summary"), previous
    return evaluate_real(folders, models["detector"], models["pose"], out_dir), {"inputs": inputs}


def _real_section(summary: dict | None, out: Path) -> str:
    from eval.real import LEGEND, summary_markdown

    if summary is None:
        return ""
    overlays = "".join(f"![{record['character']}](eval_real/overlays/{record['character']}.png)\n"
                       for record in summary["records"] if record["view"] == summary["records"][0]["view"])
    return "\n".join(["", "## The exported models on real drawings (`eval real`)", "",
                      "The shipped real children's drawings (`amateur_drawings/sample_data/characters`), each as the "
                      "drawing itself and as a synthetic phone photo of it, through the same animation path "
                      "(`amateur-drawings eval real`; table in `eval_real/summary.md`). Models trained a few minutes on "
                      "synthetic data; `amateur-drawings models build` trains the default models for real drawings.",
                      "", summary_markdown(summary), LEGEND, "", overlays])


def _preamble(data: QuickstartResult, models: dict[str, Path], exported: dict, animations: list[dict]) -> str:
    out = data.out_dir
    lines = ["## The quickstart", "",
             f"Synthetic dataset `{data.annotations.relative_to(out)}` (validation: `validation.json`, statistics: "
             "`stats.md`, splits: `splits/`), a small training-set-size sweep in `sweep/` (its own tables in "
             "`sweep/tables/`), the animation-success evaluation of every run in `sweep/success/`, the ONNX export of "
             "the best models in `models/` and animations made with them in `animations/`.", "",
             "![gallery of the synthetic dataset](gallery.png)", ""]
    if models:
        described = []
        for task, path in models.items():
            source = exported.get(task, {}).get("source", {})
            described.append(f"`{path.relative_to(out)}` (training set {source.get('train_size')}, validation "
                             f"{source.get('metric')} {source.get('value', float('nan')):.3f})")
        lines += ["Exported models: " + ", ".join(described) + ". After a few minutes of CPU training from scratch "
                  "they are far from the paper's fine-tuned models: the photo animation shows what they make of an "
                  "unseen drawing, the ground-truth one what it should look like.", ""]
    for animation in animations:
        if "error" in animation:
            lines += [f"**{animation['name']}**: no animation: {animation['error']}", ""]
            continue
        gif = Path(animation["gif"])
        lines += [f"**{animation['name']}** ({animation['source']}; {animation['frames']} frames at "
                  f"{animation['fps']} fps, {animation['seconds']} s):", "",
                  f"![{animation['name']}]({gif.relative_to(out)})", ""]
    return "\n".join(lines)
