"""The training-set-size sweep: planning, skipping finished runs, the noisy row, and Table 1 / the plot."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import pytest

from amateur_drawings.cli.main import main
from amateur_drawings.config import load_config
from amateur_drawings.config.loader import parse_override
from training.sweep import SweepConfig, run_sweep

REPO = Path(__file__).resolve().parents[2]


def _sweep_yaml(tmp_path: Path, synthetic_data: dict, extra: str = "") -> Path:
    path = tmp_path / "sweep.yaml"
    path.write_text(
        f"annotations: {json.dumps(str(synthetic_data['annotations']))}\n"
        f"images_dir: {json.dumps(str(synthetic_data['images_dir']))}\n"
        f"noisy_annotations: {json.dumps(str(synthetic_data['noisy_annotations']))}\n"
        "splits: {val_size: 3, pool_size: 5}\n"
        "sizes: [2, 5]\n"
        "seeds: [0, 1]\n"
        "tasks:\n"
        f"  detector: {{config: {json.dumps(str(REPO / 'configs/train/maskrcnn_r18_synthetic.yaml'))}}}\n"
        f"  pose: {{config: {json.dumps(str(REPO / 'configs/train/pose_r18_synthetic.yaml'))}, "
        "overrides: ['schedule.max_iterations=1', 'data.batch_size=2', 'data.accumulation_steps=1']}\n" + extra
    )
    return path


class FakeTraining:
    """Writes a results.json whose metrics encode the run (size + seed / 100), and records each call."""

    def __init__(self):
        self.calls = []

    def __call__(self, train_config: Path, overrides: list[str], work_dir: Path, progress: bool):
        values = dict(parse_override(text) for text in overrides)
        self.calls.append((train_config.name, values))
        size = values.get(("data", "train_size"), 100)
        value = size / 10 + values[("seed",)] / 100
        metrics = {"bbox_mAP": value, "segm_mAP": value / 2} if "maskrcnn" in train_config.name else {"keypoints_mAP": value}
        work_dir.mkdir(parents=True, exist_ok=True)
        (work_dir / "results.json").write_text(json.dumps({"best_metrics": metrics}))


def test_sweep_trains_each_run_once_and_gathers_table_1(tmp_path, synthetic_data):
    resolved = load_config(_sweep_yaml(tmp_path, synthetic_data), SweepConfig)
    fake = FakeTraining()
    sweep_dir = tmp_path / "sweep"
    files = run_sweep(resolved, sweep_dir, train_one=fake)
    assert len(fake.calls) == 2 * 3 * 2  # tasks x (2 sizes + noisy) x seeds
    assert (sweep_dir / "splits" / "train_5.json").is_file() and (sweep_dir / "pose/size_2/seed_1/results.json").is_file()
    noisy = [values for name, values in fake.calls if ("data", "train_split") in values]
    assert len(noisy) == 4
    assert all(v[("data", "annotations")] == str(synthetic_data["noisy_annotations"])
               and v[("data", "val_annotations")] == str(synthetic_data["annotations"])
               and v[("data", "train_split")].endswith("noisy_pool.json") for v in noisy)

    with open(files["csv"]) as handle:
        rows = list(csv.DictReader(handle))
    assert [(row["train_set"], row["seed"]) for row in rows] == [
        ("2", "0"), ("2", "1"), ("5", "0"), ("5", "1"), ("noisy", "0"), ("noisy", "1")]
    assert float(rows[1]["bbox_mAP"]) == pytest.approx(0.21) and float(rows[1]["segm_mAP"]) == pytest.approx(0.105)
    table = files["markdown"].read_text()
    assert "| 5 | 0.505 ± 0.007 (n=2) | 0.253 ± 0.004 (n=2) | 0.505 ± 0.007 (n=2) |" in table
    assert "(noisy)" in table
    plot = cv2.imread(str(files["plot"]))
    assert plot is not None and plot.shape == (480, 720, 3) and (plot != 255).any()

    assert run_sweep(resolved, sweep_dir, train_one=fake) and len(fake.calls) == 12  # all finished: nothing runs
    (sweep_dir / "detector/size_5/seed_0/results.json").unlink()
    run_sweep(resolved, sweep_dir, train_one=fake)
    assert len(fake.calls) == 13 and fake.calls[-1][1][("data", "train_size")] == 5


def test_sweep_through_the_cli_trains_the_pose_model(tmp_path, synthetic_data, capsys):
    config = _sweep_yaml(tmp_path, synthetic_data)
    sweep_dir = tmp_path / "sweep"
    assert main(["sweep", str(config), "--sweep-dir", str(sweep_dir), "--no-progress", "--set", "sizes=[2]",
                 "seeds=[0]", "tasks={_delete_: true, pose: {config: "
                 + json.dumps(str(REPO / "configs/train/pose_r18_synthetic.yaml"))
                 + ", overrides: ['schedule.max_iterations=1', 'data.batch_size=2', 'data.accumulation_steps=1']}}"]) == 0
    out = capsys.readouterr().out
    assert "| 2 | — | — | 0." in out and "| (noisy) all but val | — | — | 0." in out
    results = json.loads((sweep_dir / "pose/noisy/seed_0/results.json").read_text())
    assert results["iteration"] == 1
    assert (sweep_dir / "config.resolved.yaml").is_file()


def test_sweep_configs_in_the_repository_load():
    paths = sorted((REPO / "configs/sweep").glob("*.yaml"))
    assert len(paths) >= 3  # a moved folder must not leave nothing to check
    for path in paths:
        config = load_config(path, SweepConfig).model
        for task in config.tasks.values():
            assert (REPO / task.config).is_file(), task.config


class FakeTrainingWithCheckpoints(FakeTraining):
    """FakeTraining that also writes latest.pth / best.pth and results.json's metric fields, as the trainer does."""

    def __call__(self, train_config: Path, overrides: list[str], work_dir: Path, progress: bool):
        super().__call__(train_config, overrides, work_dir, progress)
        (work_dir / "latest.pth").write_bytes(b"state")
        (work_dir / "best.pth").write_bytes(b"weights")
        results = json.loads((work_dir / "results.json").read_text())
        metric = "bbox_mAP" if "maskrcnn" in train_config.name else "keypoints_mAP"
        results.update(metric=metric, best_metric=results["best_metrics"][metric])
        (work_dir / "results.json").write_text(json.dumps(results))


def test_keep_training_state_false_deletes_latest_of_finished_runs_only(tmp_path, synthetic_data):
    resolved = load_config(_sweep_yaml(tmp_path, synthetic_data, "keep_training_state: false\n"), SweepConfig)
    sweep_dir = tmp_path / "sweep"
    unfinished = sweep_dir / "pose/size_5/seed_1"
    unfinished.mkdir(parents=True)
    (unfinished / "latest.pth").write_bytes(b"half-done state")

    fake = FakeTrainingWithCheckpoints()

    def train_one(train_config, overrides, work_dir, progress):
        if work_dir == unfinished:  # killed mid-run: its state must survive for the resume
            return None
        return fake(train_config, overrides, work_dir, progress)

    run_sweep(resolved, sweep_dir, train_one=train_one)
    assert (unfinished / "latest.pth").read_bytes() == b"half-done state"
    finished = sweep_dir / "detector/size_5/seed_0"
    assert (finished / "best.pth").is_file() and (finished / "results.json").is_file()
    assert not (finished / "latest.pth").exists()
    assert not list(sweep_dir.glob("*/*/*/latest.pth"))[1:]  # only the unfinished run keeps one


def test_best_checkpoints_pick_the_largest_training_set_then_the_best_seed(tmp_path, synthetic_data):
    from training.sweep import best_checkpoints

    resolved = load_config(_sweep_yaml(tmp_path, synthetic_data), SweepConfig)
    sweep_dir = tmp_path / "sweep"
    run_sweep(resolved, sweep_dir, train_one=FakeTrainingWithCheckpoints())
    chosen = best_checkpoints(sweep_dir)
    assert set(chosen) == {"detector", "pose"}
    for task, best in chosen.items():
        assert (best.size, best.seed) == (5, 1)  # size 5 beats 2; seed 1 scores 0.01 more; noisy is never chosen
        assert best.checkpoint == sweep_dir / task / "size_5/seed_1/best.pth"
        assert best.value == pytest.approx(0.51)
    assert best_checkpoints(sweep_dir, resolved.model)["pose"].metric == "keypoints_mAP"


def test_run_sweep_file_loads_the_config_and_its_overrides(tmp_path, synthetic_data, monkeypatch):
    import training.sweep as sweep

    seen = {}
    monkeypatch.setattr(sweep, "run_sweep", lambda resolved, sweep_dir, progress: seen.update(
        sizes=resolved.model.sizes, progress=progress) or {})
    sweep.run_sweep_file(_sweep_yaml(tmp_path, synthetic_data), tmp_path / "s", ["sizes=[2]"], progress=False)
    assert seen == {"sizes": (2,), "progress": False}


def test_shipped_relative_config_paths_resolve_from_any_working_directory(tmp_path, monkeypatch):
    from training.sweep import resolve_config_path

    monkeypatch.chdir(tmp_path)
    found = resolve_config_path("configs/train/pose_r18w32_sweep_cpu.yaml")
    assert found.is_absolute() and found.is_file()
    (tmp_path / "configs" / "train").mkdir(parents=True)
    mine = tmp_path / "configs" / "train" / "pose_r18w32_sweep_cpu.yaml"
    mine.write_text("{}")
    assert resolve_config_path("configs/train/pose_r18w32_sweep_cpu.yaml").resolve() == mine  # the user's own first
    assert resolve_config_path("nowhere.yaml") == __import__("pathlib").Path("nowhere.yaml")
