"""How curation's cost grows with the number of uploads: per stage wall time, CPU time, images/s and peak memory
on synthetic upload streams, the candidate search's recall against exact at larger N, and a projection to the
paper's 1.7M uploads.

Part 1, end to end (``--sizes``, default 1000,3000): the README's curation (``configs/filter/stream_cpu.yaml``) on a
synthetic upload stream of each size (written once and cached under ``bench/_data/``), each stage in a fresh
process so that its peak resident memory is its own (``os.wait4``'s ``ru_maxrss``):

- embedding training (``embed.steps`` steps of ``embed.batch_size`` whatever N is, after loading every upload's
  box crop), embedding extraction (box crops and whole images), decode + signals (hashes,
  ORB, statistics), clustering (k-means), cluster gallery (a review page), cluster decisions + out-of-domain scores
  + image page, candidate search (:func:`filtering.dedup.candidate_pairs`, alone), pair verification + grouping
  (``stage_dedup`` on the image page's decisions, minus the candidate search it repeats), review pages, report.

Part 2, candidate search only (``--search-sizes``, default 10000,30000,100000): the largest part-1 run's stored
embeddings (box crop and whole image, 2048-d each) and hashes, with distractor rows added up to N (each a random
stored row moved far from it: Gaussian noise of twice the rows' median nearest-neighbour distance on the
embeddings, 20 of 64 bits flipped in every hash), so that the true pairs are the stream's. For each N: the exact
(flat) search and approximate ones (``--plans``: IVF at several probes, with and without PCA, HNSW at several
``ef_search``); recall = the share of the exact search's true candidate pairs (pairs
of one drawing's uploads) that the approximate search also finds. Exact's time at large N is measured on a sample of queries and
scaled by the number of queries (a flat search costs the same per query).

Part 3: a fit of ``time = a * N^b`` per stage and the projection to 1.7M uploads on these 2 cores and on 64 (the
per-shard stages divided by the cores, 32 times these; the pages and report not); memory per stage as a straight
line through the peaks (its slope: the bytes an upload that still grow with N).

    python bench/bench_curation_scale.py [--sizes 1000,3000] [--search-sizes 10000,30000,100000] [--seed 11]
    python bench/bench_curation_scale.py --sizes 1000 --search-sizes "" --baseline-root BASE --set embed.steps=0
    python bench/bench_curation_scale.py --sizes 10000 --keep-runs --resume --search-sizes ""

``--baseline-root BASE``: a checkout of older code (``git archive COMMIT | tar -x -C BASE``) runs every size too, in the
same call, on the same stream, and the table gives each stage's CPU time by both and the ratio. ``--resume``: a call
that was cut (``kill``, the end of a session) is run again with the same arguments and goes on at the first stage it
had not finished (``bench_stages.json`` in each size's work folder), that stage at its last finished shard.

Writes ``bench/_data/scale/results.json`` and ``scale.png`` (log-log time against N).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from amateur_drawings.util.fileio import atomic_write_text
# part 2, the candidate search against exact on stored arrays, is bench/_curation_search_curve.py
from _filter_common import stream_config  # noqa: E402
from _curation_search_curve import _stored, describe, merge_curves, parse_plans, search_curve  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "bench" / "_data"
CONFIG = ROOT / "configs" / "filter" / "stream_cpu.yaml"
PAPER_UPLOADS = 1_700_000
STAGES = ("embedding training", "embedding extraction", "decode + signals", "clustering", "cluster gallery",
          "cluster decisions + image page", "candidate search", "pair verification", "review pages", "report")
PER_SHARD = ("embedding extraction", "decode + signals", "pair verification")  # spread over workers
PARALLEL = ("clustering", "candidate search", "cluster decisions + image page")  # faiss / BLAS threads


def _config(stream: Path, work: Path, extra: list[str]):
    return stream_config(CONFIG, stream, work, extra)


def run_stage(name: str, config) -> dict:
    """One stage, in this (fresh) process; returns facts worth printing."""
    from filtering import cluster as clustering
    from filtering import dedup as duplicates
    from filtering import pipeline
    from filtering.extract import load_embeddings
    from filtering.layout import read_json
    from filtering.report import write_report

    paths = pipeline.Paths(config.work_dir)
    if name == "embedding training":  # embed.steps steps whatever N is (the crops loaded first are per image)
        from filtering.embed_train import train_embedding
        from filtering.items import list_items

        items = list_items(config.input.images_dir, config.input.coco_file)
        train_embedding(config.embed, config.input.images_dir, items, paths.train,
                        bbox_margin=config.extract.bbox_margin, progress=False)
        return {"steps": config.embed.steps}
    elif name == "embedding extraction":
        if config.checkpoint is None:  # the model the training stage made
            from filtering.embed_train import MODEL_FILE

            config = config.model_copy(update={"checkpoint": str(paths.train / MODEL_FILE)})
        pipeline.stage_embed(config, progress=False)
    elif name == "decode + signals":
        pipeline.stage_signals(config, progress=False)
    elif name == "clustering":
        embeddings, manifest = load_embeddings(paths.features)
        record = clustering.cluster_embeddings(pipeline._cluster_features(config, embeddings), manifest,
                                               paths.cluster, config.cluster)
        return {"clusters": record["num_clusters"]}
    elif name == "cluster gallery":
        pipeline.stage_cluster(config, progress=False)  # reuses the clustering: writes the gallery page
    elif name == "cluster decisions + image page":
        pipeline.stage_apply_clusters(config)
        return {"shown": pipeline._domain_retained(config).get("shown")}
    elif name == "candidate search":
        embeddings, manifest = load_embeddings(paths.features)
        rows = np.array(json.loads((paths.image_review / "retained.json").read_text())["rows"], np.int64)
        record, signals = pipeline.image_signals(config)
        pairs, scales = pipeline.dedup_candidates(config, embeddings, manifest, rows, record, signals)
        plan = scales["candidate_search"]
        return {"candidates": int(len(pairs)), "search": plan["method"]}
    elif name == "pair verification":
        kept = read_json(paths.image_review / "retained.json", "image review") if config.image_review.enabled else None
        retained = pipeline.stage_dedup(config, kept)  # the image page's decisions as the stage before left them
        return {"candidates": retained["num_candidates"], "groups": retained["num_groups"]}
    elif name == "review pages":
        pipeline.stage_review_export(config)
    elif name == "imports only":
        pass  # the floor every stage's process stands on: the interpreter, torch, faiss, OpenCV, scikit-learn
    elif name == "report":
        scores = write_report(config).get("scores", {})
        return {key: scores.get(key) for key in ("distinct_drawings", "out_of_domain", "near_duplicates")}
    return {}


def _child(name: str, stream: Path, work: Path, extra: list[str], root: Path = ROOT) -> dict:
    """One stage in a fresh process of the checkout at ``root`` (its own bench script and code: a baseline)."""
    command = [sys.executable, str(root / "bench" / Path(__file__).name), "--stage", name, "--stream", str(stream),
               "--work", str(work), "--set", *extra]
    start = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.PIPE, text=True, cwd=root,
                               env={**os.environ, "PYTHONPATH": str(root)})
    out = process.stdout.read()
    _, status, usage = os.wait4(process.pid, 0)
    wall = time.perf_counter() - start
    if status != 0:
        raise SystemExit(f"stage {name!r} failed (status {status}); run it alone: {' '.join(command)}")
    result = json.loads(out.strip().splitlines()[-1])
    # The stage's own wall and CPU time (imports excluded: every stage pays them once per process); the process's
    # CPU and peak resident memory (imports included: a worker pays them too).
    return {"stage": name, "wall_s": result["wall_s"], "cpu_s": result["cpu_s"], "process_wall_s": wall,
            "process_cpu_s": usage.ru_utime + usage.ru_stime, "peak_rss_mb": usage.ru_maxrss / 1024,
            "peak_anon_mb": result.get("peak_anon_mb"), "peak_file_mb": result.get("peak_file_mb"),
            "facts": result["facts"], "load_average": os.getloadavg()[0]}


def stream_of(size: int, seed: int) -> tuple[Path, float | None]:
    """The cached stream of ``size`` uploads (written when missing: seconds it took, else None)."""
    from amateur_drawings.synth import SynthConfig
    from amateur_drawings.synth.uploads import write_upload_stream

    stream = DATA / f"stream_seed{seed}_n{size}"
    if (stream / "truth.json").exists():
        return stream, None
    start = time.perf_counter()
    write_upload_stream(stream, size, seed, SynthConfig.model_validate({"photo": {"image_long_side_px": 192}}),
                        progress=False)
    return stream, time.perf_counter() - start


class _MemorySampler:
    """The peak of the process's private (anonymous) resident memory and of its resident file pages, sampled from
    ``/proc/self/status`` every 0.1 s in a thread: the resident set (``ru_maxrss``) also counts the pages of the
    memory-mapped arrays a stage has read, which the kernel drops when memory is short, so it grows with what
    was read even when what is held does not."""

    def __init__(self, every_s: float = 0.1):
        import threading

        self.peak = {"RssAnon": 0, "RssFile": 0}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(every_s,), daemon=True)
        self._thread.start()

    def _sample(self) -> None:
        try:
            with open("/proc/self/status", encoding="ascii") as handle:
                for line in handle:
                    key = line.split(":", 1)[0]
                    if key in self.peak:
                        self.peak[key] = max(self.peak[key], int(line.split()[1]))
        except OSError:
            pass

    def _run(self, every_s: float) -> None:
        while not self._stop.wait(every_s):
            self._sample()

    def stop(self) -> dict:
        self._sample()
        self._stop.set()
        self._thread.join()
        return {"peak_anon_mb": self.peak["RssAnon"] / 1024, "peak_file_mb": self.peak["RssFile"] / 1024}


PROGRESS_FILE = "bench_stages.json"


def _stages_of(root: Path) -> tuple[str, ...]:
    """The stages (``STAGES``) of a checkout's bench script (a baseline's may lack a newer one, such as the
    training stage)."""
    import ast

    tree = ast.parse((root / "bench" / Path(__file__).name).read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "STAGES" for t in node.targets):
            return tuple(ast.literal_eval(node.value))
    raise SystemExit(f"{root}: its bench script names no STAGES")


def run_size(size: int, seed: int, extra: list[str], work: Path, resume: bool, root: Path = ROOT) -> dict:
    """Every stage at ``size`` uploads in ``work``, by the checkout at ``root``. With ``resume``, the stages
    finished by an earlier call (``work/bench_stages.json``) are kept and the rest run (the stages themselves
    resume at their last finished shard); a stage that was cut is marked ``resumed`` (its CPU counts only what
    ran after the cut)."""
    stream, generated_s = stream_of(size, seed)
    progress_path = work / PROGRESS_FILE
    done = json.loads(progress_path.read_text()) if resume and progress_path.exists() else None
    if done is None or done.get("set") != extra:
        shutil.rmtree(work, ignore_errors=True)
        done = {"set": extra, "stages": [], "started": None}
    work.mkdir(parents=True, exist_ok=True)
    label = "" if root == ROOT else f" (baseline {root})"
    if "imports_only" not in done:
        done["imports_only"] = _child("imports only", stream, work, extra, root)
        print(f"  a stage's process with its imports alone{label}: {done['imports_only']['process_cpu_s']:.1f} s CPU, "
              f"{done['imports_only']['peak_rss_mb']:.0f} MB", flush=True)
    finished = {s["stage"] for s in done["stages"]}
    for name in _stages_of(root):
        if name in finished:
            continue
        cut = done.get("started") == name
        done["started"] = name
        atomic_write_text(progress_path, json.dumps(done, indent=1))
        stage = _child(name, stream, work, extra, root)
        stage["resumed"] = cut
        done["stages"].append(stage)
        done["started"] = None
        atomic_write_text(progress_path, json.dumps(done, indent=1))
        anon = f", private {stage['peak_anon_mb']:.0f} MB" if stage.get("peak_anon_mb") else ""
        print(f"  n={size}{label} {name}: {stage['wall_s']:.1f} s wall, {stage['cpu_s']:.1f} s CPU, "
              f"{stage['peak_rss_mb']:.0f} MB{anon}{' (resumed after a cut)' if cut else ''}; load "
              f"{os.getloadavg()[0]:.1f}", flush=True)
    stages = [dict(s) for s in done["stages"]]
    search = next(s for s in stages if s["stage"] == "candidate search")
    verify = next(s for s in stages if s["stage"] == "pair verification")
    verify["wall_s"] = max(0.0, verify["wall_s"] - search["wall_s"])  # stage_dedup repeats the search
    verify["cpu_s"] = max(0.0, verify["cpu_s"] - search["cpu_s"])
    return {"size": size, "stream": str(stream), "generated_s": generated_s, "work": str(work), "set": extra,
            "stages": stages, "imports_only": done["imports_only"], "load_average": os.getloadavg()[0]}


def end_to_end(sizes: list[int], seed: int, extra: list[str], resume: bool = False,
               baseline: Path | None = None) -> list[dict]:
    """:func:`run_size` for each size, and with ``baseline`` (another checkout) the same stream through its code
    in the same call: ``run["baseline"]``."""
    runs = []
    for size in sizes:
        run = run_size(size, seed, extra, DATA / "scale" / f"work_n{size}", resume)
        if baseline is not None:
            run["baseline"] = run_size(size, seed, extra, DATA / "scale" / f"work_n{size}_baseline", resume, baseline)
            run["baseline"]["root"] = str(baseline)
        runs.append(run)
    return runs


# --- part 3: fit, projection, plot ----------------------------------------------------------------------------
def _stage(run: dict, name: str) -> dict | None:
    """A run's record of stage ``name`` (None when that run had no such stage)."""
    return next((s for s in run["stages"] if s["stage"] == name), None)


def fit_power(sizes: list[float], values: list[float]) -> tuple[float, float]:
    """``(a, b)`` of ``value = a * size^b`` by least squares on logs (b = 1 from a single point)."""
    sizes, values = np.asarray(sizes, float), np.maximum(np.asarray(values, float), 1e-6)
    if len(sizes) < 2:
        return float(values[0] / sizes[0]), 1.0
    b, log_a = np.polyfit(np.log(sizes), np.log(values), 1)
    return float(np.exp(log_a)), float(b)


def projection(runs: list[dict], curve: list[dict], target: int = PAPER_UPLOADS, cores: int = 64) -> list[dict]:
    """Per stage: ``cpu = a N^b`` fitted over the runs (the candidate search over the IVF curve at recall >= 0.99),
    then hours at ``target`` uploads on 2 and on ``cores`` cores, the CPU time divided by the cores for the stages
    that spread over workers or threads, not for the single-threaded pages and report (CPU time, not wall: on this
    shared machine a stage's wall time is mostly waiting for a core)."""
    rows = []
    for name in STAGES:
        cells = [(r["size"], _stage(r, name)) for r in runs]
        cells = [(n, c) for n, c in cells if c is not None]
        if not cells:
            continue
        sizes = [n for n, _ in cells]
        cpus = [c["cpu_s"] for _, c in cells]
        peaks = [c["peak_rss_mb"] for _, c in cells]
        private = [c.get("peak_anon_mb") for _, c in cells]
        a, b = fit_power(sizes, cpus)
        if name == "embedding training":  # embed.steps steps whatever N is (the crops capped by max_train_images)
            # its data loader's CPU too (a stage's CPU counts it from this change on; before, the process's CPU less
            # what the imports alone cost)
            last, stage = runs[-1], _stage(runs[-1], name)
            process = stage["process_cpu_s"] - last["imports_only"]["process_cpu_s"] \
                if stage is not None and "imports_only" in last else 0.0
            a, b = max(cpus[-1], process), 0.0
        if name == "candidate search" and curve:  # the measured IVF curve at larger N
            best = [min((i for i in c["approximate"] if i["recall_of_exact"] >= 0.99), key=lambda i: i["cpu_s"],
                        default=None) for c in curve]
            points = [(c["size"], i["cpu_s"]) for c, i in zip(curve, best) if i is not None]
            if points:
                a, b = fit_power([p[0] for p in points], [p[1] for p in points])
        cpu = a * target ** b
        spread = name in PER_SHARD + PARALLEL
        # memory: a straight line through the peaks (what is bounded is the intercept; the slope is what still grows
        # with N, in bytes an upload); none from a single size
        slope, intercept = np.polyfit(sizes, peaks, 1) if len(sizes) > 1 else (np.nan, np.nan)
        private_slope, private_intercept = np.polyfit(sizes, private, 1) if len(sizes) > 1 and all(private) \
            else (np.nan, np.nan)
        rows.append({"stage": name, "exponent": round(b, 3), "cpu_hours": cpu / 3600,
                     "hours_2_cores": cpu / (2 if spread else 1) / 3600,
                     "hours_64_cores": cpu / (cores if spread else 1) / 3600,
                     "peak_gb_projected": (intercept + slope * target) / 1024, "peak_mb_intercept": intercept,
                     "bytes_per_upload": slope * 2 ** 20, "private_bytes_per_upload": private_slope * 2 ** 20,
                     "private_gb_projected": (private_intercept + private_slope * target) / 1024})
    return rows


def plot(runs: list[dict], curve: list[dict], path: Path) -> None:
    import cv2

    from amateur_drawings.viz.plots import BLACK, FONT, draw_log_size_axes
    from amateur_drawings.viz.overlays import save_png

    width, height, left, top, right, bottom = 900, 560, 70, 40, 250, 50
    image = np.full((height, width, 3), 255, np.uint8)
    sizes = [r["size"] for r in runs] + [c["size"] for c in curve]
    values = [s["cpu_s"] for r in runs for s in r["stages"]] + [sum(s["cpu_s"] for s in r["stages"]) for r in runs] + \
        [c["exact"]["cpu_s"] for c in curve] + [i["cpu_s"] for c in curve for i in c["approximate"]]
    to_px = draw_log_size_axes(image, (left, top, width - right, height - bottom), sizes, max(values),
                               y_log_min=max(min(values), 1e-2))
    colours = [tuple(int(c) for c in cv2.applyColorMap(np.uint8([[i * 255 // max(1, len(STAGES) + 1)]]),
                                                       cv2.COLORMAP_TURBO)[0, 0][::-1]) for i in range(len(STAGES) + 2)]
    # Training is left out: embed.steps steps whatever N is (and the sizes may have been run with other steps).
    per_image = [name for name in STAGES if name != "embedding training"]
    series = [("total but training", [(r["size"], sum(s["cpu_s"] for s in r["stages"] if s["stage"] in per_image))
                                      for r in runs])]
    series += [(name, [(r["size"], _stage(r, name)["cpu_s"]) for r in runs if _stage(r, name) is not None])
               for name in per_image]
    series.append(("search, exact (stored)", [(c["size"], c["exact"]["cpu_s"]) for c in curve]))
    series.append(("search, ANN >= 0.99", [(c["size"], min((i["cpu_s"] for i in c["approximate"]
                                                             if i["recall_of_exact"] >= 0.99), default=np.nan))
                                           for c in curve]))
    for number, (name, points) in enumerate(series):
        points = [p for p in points if np.isfinite(p[1])]
        pixels = [to_px(size, value) for size, value in points]
        for a, b in zip(pixels, pixels[1:]):
            cv2.line(image, a, b, colours[number], 2, cv2.LINE_AA)
        for p in pixels:
            cv2.circle(image, p, 4, colours[number], -1, cv2.LINE_AA)
        cv2.putText(image, name, (width - right + 10, top + 18 * number + 10), FONT, 0.42, colours[number], 1,
                    cv2.LINE_AA)
    cv2.putText(image, "CPU seconds against uploads N (log-log), synthetic upload streams, 2 shared cores", (left, 24), FONT, 0.5, BLACK, 1,
                cv2.LINE_AA)
    save_png(path, image)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000,3000")
    parser.add_argument("--search-sizes", default="10000,30000,100000")
    parser.add_argument("--plans", default="ivf:probes=32;ivf:probes=64;ivf:probes=128;ivf:probes=64,pca_dims=0;"
                        "hnsw:ef_search=64;hnsw:ef_search=128;hnsw:ef_search=256",
                        help="the approximate searches measured against exact (METHOD:KEY=VALUE,...; ...)")
    parser.add_argument("--exact-queries", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    parser.add_argument("--search-only", action="store_true",
                        help="reuse the end-to-end runs of the last call (bench/_data/scale/end_to_end.json)")
    parser.add_argument("--keep-runs", action="store_true",
                        help="keep the last call's end-to-end runs of other sizes beside the sizes run now (and its "
                        "search curve: other sizes, and at a size measured again its other plans)")
    parser.add_argument("--stored-from", help="the work folder whose stored arrays part 2 uses (default: the last run)")
    parser.add_argument("--stored-stream", help="its stream folder")
    parser.add_argument("--resume", action="store_true",
                        help="keep the stages a cut call of these sizes finished (their work folders) and run the rest")
    parser.add_argument("--baseline-root", help="another checkout (e.g. `git archive` of an older commit): each size "
                        "also runs through its code, in this call, and the table compares the two")
    parser.add_argument("--stage", help=argparse.SUPPRESS)
    parser.add_argument("--stream", help=argparse.SUPPRESS)
    parser.add_argument("--work", help=argparse.SUPPRESS)
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # more threads only spin on these shared cores
    if args.stage:  # a child: the imports first, so that the stage's time is its own
        import filtering.pipeline  # noqa: F401
        import filtering.report  # noqa: F401

        config = _config(Path(args.stream), Path(args.work), args.set)
        import resource

        def children_cpu() -> float:  # worker processes the stage started and reaped (the training's data loader)
            usage = resource.getrusage(resource.RUSAGE_CHILDREN)
            return usage.ru_utime + usage.ru_stime

        sampler = _MemorySampler()
        wall, cpu, workers = time.perf_counter(), time.process_time(), children_cpu()
        facts = run_stage(args.stage, config)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu + children_cpu() - workers
        print(json.dumps({"facts": facts, "wall_s": wall, "cpu_s": cpu, **sampler.stop()}, default=str))
        return
    print(f"load average {os.getloadavg()[0]:.1f} at the start, {os.cpu_count()} cores, OMP_NUM_THREADS "
          f"{os.environ['OMP_NUM_THREADS']}; config {CONFIG.relative_to(ROOT)} {' '.join(args.set)}", flush=True)
    out = DATA / "scale"
    out.mkdir(parents=True, exist_ok=True)
    if args.search_only:
        runs = json.loads((out / "end_to_end.json").read_text())
    elif not args.sizes:
        runs = []
    else:
        sizes = [int(s) for s in args.sizes.split(",") if s]
        kept = [r for r in json.loads((out / "end_to_end.json").read_text()) if r["size"] not in sizes] \
            if args.keep_runs and (out / "end_to_end.json").exists() else []
        baseline = Path(args.baseline_root).resolve() if args.baseline_root else None
        runs = sorted(kept + end_to_end(sizes, args.seed, args.set, args.resume, baseline), key=lambda r: r["size"])
        atomic_write_text(out / "end_to_end.json", json.dumps(runs, indent=1))
    search_sizes = [int(s) for s in args.search_sizes.split(",") if s]
    if search_sizes:
        work, stream = (args.stored_from, args.stored_stream) if args.stored_from else (runs[-1]["work"],
                                                                                      runs[-1]["stream"])
        stored = _stored(Path(work), Path(stream))
        print(f"candidate search on {len(stored['groups'])} stored in-domain rows of {work} plus distractors",
              flush=True)
        curve = search_curve(stored, search_sizes, parse_plans(args.plans), args.seed, args.exact_queries)
        if args.keep_runs and (out / "search.json").exists():
            curve = merge_curves(json.loads((out / "search.json").read_text()), curve)
        atomic_write_text(out / "search.json", json.dumps(curve, indent=1))
    else:
        curve = json.loads((out / "search.json").read_text()) if (out / "search.json").exists() else []
    if not runs:
        return
    projected = projection(runs, curve)
    atomic_write_text(out / "results.json", json.dumps({"runs": runs, "search": curve, "projection": projected}, indent=1))
    plot(runs, curve, out / "scale.png")
    sizes = [r["size"] for r in runs]
    print("\n| stage | " + " | ".join(f"N={n:,}: CPU s / wall s / images per CPU s / peak MB (private)" for n in sizes)
          + " | CPU per image, last / first |\n|---|" + "---|" * (len(sizes) + 1))
    for name in STAGES:
        cells = [_stage(r, name) for r in runs]
        known = [(c, n) for c, n in zip(cells, sizes) if c is not None]
        if not known:
            continue
        ratio = (known[-1][0]["cpu_s"] / known[-1][1]) / max(known[0][0]["cpu_s"] / known[0][1], 1e-9)
        print(f"| {name} | " + " | ".join("" if c is None else f"{c['cpu_s']:.1f} / {c['wall_s']:.0f} / "
                                         f"{n / max(c['cpu_s'], 1e-9):.0f} / {c['peak_rss_mb']:.0f}"
                                         + (f" ({c['peak_anon_mb']:.0f})" if c.get("peak_anon_mb") else "")
                                         + (" (resumed)" if c.get("resumed") else "")
                                         for c, n in zip(cells, sizes)) + f" | {ratio:.2f} |")
    per_image = [name for name in STAGES if name != "embedding training"]
    totals = [sum(s["cpu_s"] for s in r["stages"] if s["stage"] in per_image) for r in runs]
    walls = [sum(s["wall_s"] for s in r["stages"] if s["stage"] in per_image) for r in runs]
    peaks = [max(s["peak_rss_mb"] for s in r["stages"]) for r in runs]
    print("| total but training | " + " | ".join(f"{t:.0f} CPU s ({t / n * 1e3:.1f} ms an image), {w:.0f} s wall, "
                                               f"peak {p:.0f} MB" for t, w, p, n in zip(totals, walls, peaks, sizes))
          + f" | {(totals[-1] / sizes[-1]) / (totals[0] / sizes[0]):.2f} |")
    print("runs: " + "; ".join(f"N={r['size']:,}: --set {' '.join(r.get('set', [])) or '(none)'}, load "
                               f"{r['load_average']:.1f} at its end" for r in runs))
    for run in (r for r in runs if "baseline" in r):
        base = run["baseline"]
        print(f"\nN={run['size']:,}, ours against the baseline ({base['root']}) on the same stream, one call:")
        print("| stage | baseline CPU s | ours CPU s | baseline / ours | peak MB baseline / ours |\n|---|---:|---:|---:|---|")
        for name in STAGES:
            ours, theirs = _stage(run, name), _stage(base, name)
            if ours is None or theirs is None:
                continue
            print(f"| {name} | {theirs['cpu_s']:.1f} | {ours['cpu_s']:.1f} | "
                  f"{theirs['cpu_s'] / max(ours['cpu_s'], 1e-9):.2f} | "
                  f"{theirs['peak_rss_mb']:.0f} / {ours['peak_rss_mb']:.0f} |")
        both = [n for n in per_image if _stage(run, n) is not None and _stage(base, n) is not None]
        ours_total = sum(_stage(run, n)["cpu_s"] for n in both)
        theirs_total = sum(_stage(base, n)["cpu_s"] for n in both)
        print(f"| total but training | {theirs_total:.1f} ({theirs_total / run['size'] * 1e3:.1f} ms an image) | "
              f"{ours_total:.1f} ({ours_total / run['size'] * 1e3:.1f} ms an image) | "
              f"{theirs_total / max(ours_total, 1e-9):.2f} | |")
        for key in ("out_of_domain", "near_duplicates", "distinct_drawings"):
            a = (_stage(base, "report") or {}).get("facts", {}).get(key)
            b = (_stage(run, "report") or {}).get("facts", {}).get(key)
            print(f"  report {key}: baseline {json.dumps(a, default=str)[:300]}; ours {json.dumps(b, default=str)[:300]}"
                  f"{'; the same' if a == b else ''}")
    print("\ncandidate search on stored arrays (the last run's in-domain rows plus distractors):")
    for c in curve:
        best = min((i for i in c["approximate"] if i["recall_of_exact"] >= 0.99), key=lambda i: i["cpu_s"], default=None)
        line = "; ".join(f"{describe(i)}: recall {i['recall_of_exact']:.4f} {i['cpu_s']:.1f} CPU s"
                         for i in c["approximate"])
        print(f"  N={c['size']:,}: exact {c['exact']['cpu_s']:.1f} CPU s ({c['true_pairs_exact']} true pairs); {line}"
              + (f"; the cheapest at recall >= 0.99: {describe(best)}, exact / it {c['exact']['cpu_s'] / best['cpu_s']:.1f}x"
                 if best else "; none reached 0.99"))
    print(f"\nprojection to {PAPER_UPLOADS:,} uploads (CPU time = a N^b per stage over the sizes run, the candidate "
          "search over the IVF curve; hours = CPU time / cores for the per-shard and threaded stages, not the pages):")
    for row in projected:
        print(f"  {row['stage']}: CPU ~ N^{row['exponent']}, {row['cpu_hours']:.1f} CPU h: {row['hours_2_cores']:.1f} h "
              f"on 2 cores, {row['hours_64_cores']:.2f} h on 64; peak private memory {row['private_gb_projected']:.1f} GB "
              f"({row['private_bytes_per_upload']:.0f} bytes an upload; resident {row['peak_gb_projected']:.1f} GB, "
              f"{row['bytes_per_upload']:.0f} bytes an upload), were it to grow on as from the first size to the "
              f"last (no cap that starts later counted)")
    print(f"  total: {sum(r['hours_2_cores'] for r in projected):.1f} h on 2 cores, "
          f"{sum(r['hours_64_cores'] for r in projected):.1f} h on 64")
    print(f"wrote {out / 'results.json'} and {out / 'scale.png'}; load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
