"""The console script, end to end on tiny synthetic data."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from amateur_drawings.cli.main import main
from amateur_drawings.config import load_config

REPO = Path(__file__).resolve().parents[2]
SMALL = ["synth.photo.image_long_side_px=256"]


@pytest.fixture(scope="module")
def synth_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    # `synth` configures SynthConfig itself; `quickstart` nests it under `synth.`
    assert main(["synth", str(out), "--num", "6", "--seed", "1", "--set", "photo.image_long_side_px=256"]) == 0
    return out


def test_help_everywhere():
    for argv in (["--help"], ["data", "--help"], ["data", "validate", "--help"], ["synth", "--help"],
                 ["segment", "--help"], ["quickstart", "--help"], ["data", "split", "--help"]):
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 0


def test_synth_writes_coco_and_images(synth_dir):
    coco = json.loads((synth_dir / "annotations.json").read_text())
    assert len(coco["images"]) == 6
    assert all((synth_dir / "images" / image["file_name"]).is_file() for image in coco["images"])
    assert (synth_dir / "annotations_noisy.json").is_file()


def test_validate_clean_file(synth_dir, capsys, tmp_path):
    report = tmp_path / "report.json"
    code = main(["data", "validate", str(synth_dir / "annotations.json"), "--images", str(synth_dir / "images"),
                 "--report", str(report)])
    assert code == 0
    assert "valid" in capsys.readouterr().out
    assert json.loads(report.read_text())["image_files"]["summary"]["ok"] == 6


def _broken(synth_dir, tmp_path) -> Path:
    coco = json.loads((synth_dir / "annotations.json").read_text())
    coco["annotations"][0]["keypoints"] = coco["annotations"][0]["keypoints"][:48]
    coco["annotations"][1]["image_id"] = 999
    coco["annotations"][2]["bbox"][2] = 0
    path = tmp_path / "broken.json"
    path.write_text(json.dumps(coco))
    return path


def test_validate_lists_every_problem_and_leaves_the_file_alone(synth_dir, capsys, tmp_path):
    path = _broken(synth_dir, tmp_path)
    before = path.read_bytes()
    assert main(["data", "validate", str(path)]) == 1
    out = capsys.readouterr().out
    assert "annotations[0].keypoints: expected 51 numbers, got 48" in out
    assert "annotations[1].image_id: refers to image id 999, which does not exist" in out
    assert "annotations[2].bbox: zero-area box" in out
    assert path.read_bytes() == before
    report = json.loads(path.with_suffix(".validation.json").read_text())
    assert len(report["problems"]) >= 3


def test_validate_lenient_skips_and_reports(synth_dir, capsys, tmp_path):
    path = _broken(synth_dir, tmp_path)
    report = tmp_path / "skipped.json"
    assert main(["data", "validate", str(path), "--lenient", "--report", str(report)]) == 0
    skipped = json.loads(report.read_text())["skipped"]
    assert {entry["location"] for entry in skipped} >= {"annotations[0].keypoints", "annotations[1].image_id"}


def test_validate_reports_missing_and_inconsistent_images(synth_dir, capsys, tmp_path):
    images = tmp_path / "images"
    shutil.copytree(synth_dir / "images", images)
    files = sorted(images.iterdir())
    files[0].unlink()
    cv2.imwrite(str(files[1]), np.zeros((20, 100, 3), np.uint8))
    assert main(["data", "validate", str(synth_dir / "annotations.json"), "--images", str(images),
                 "--report", str(tmp_path / "r.json")]) == 1
    out = capsys.readouterr().out
    assert "missing" in out and "inconsistent" in out


def test_error_is_one_line_and_nonzero(tmp_path, capsys):
    assert main(["data", "stats", str(tmp_path / "nope.json")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "nope.json" in err[0]


def test_stats_split_show(synth_dir, tmp_path, capsys):
    ann = str(synth_dir / "annotations.json")
    assert main(["data", "stats", ann, "--out", str(tmp_path / "stats")]) == 0
    assert json.loads((tmp_path / "stats" / "stats.json").read_text())["num_images"] == 6
    assert main(["data", "split", ann, "--out", str(tmp_path / "splits"), "--val-size", "2", "--pool-size", "4",
                 "--sizes", "2,4"]) == 0
    index = json.loads((tmp_path / "splits" / "index.json").read_text())
    assert index["splits"]["train_2"]["num_images"] == 2
    assert main(["data", "split", ann, "--out", str(tmp_path / "s2")]) == 1  # 6 images < 500 + 2000
    assert "val_size 500" in capsys.readouterr().err
    gallery = tmp_path / "gallery.png"
    assert main(["data", "show", ann, "--images", str(synth_dir / "images"), "--out", str(gallery),
                 "--num", "4", "--columns", "2", "--tile-size", "128"]) == 0
    assert cv2.imread(str(gallery)) is not None


def test_segment_reproduces_the_shared_reference_mask(tmp_path, sample_data_dir):
    out = tmp_path / "mask.png"
    assert main(["segment", str(sample_data_dir / "characters" / "char1" / "texture.png"), "--out", str(out)]) == 0
    ours = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE) > 127
    reference = cv2.imread(str(sample_data_dir / "characters" / "char1" / "mask.png"), cv2.IMREAD_GRAYSCALE) > 127
    assert (ours & reference).sum() / (ours | reference).sum() >= 0.99


def test_segment_bad_bbox_is_a_clear_error(tmp_path, capsys, sample_data_dir):
    code = main(["segment", str(sample_data_dir / "characters" / "char1" / "texture.png"), "--bbox", "0,0,5000,10",
                 "--out", str(tmp_path / "m.png")])
    assert code == 1
    assert "texture.png" in capsys.readouterr().err


def test_quickstart_runs_and_reuses(tmp_path):
    out = tmp_path / "qs"
    argv = ["quickstart", "--out", str(out), "--num", "8", "--workers", "1", "--data-only", "--set", *SMALL]
    assert main(argv) == 0
    for name in ("report.md", "gallery.png", "stats.md", "splits/index.json", "validation.json",
                 "config.resolved.yaml", "data/annotations.json"):
        assert (out / name).is_file(), name
    stamp = (out / "data" / "annotations.json").stat().st_mtime_ns
    # another worker count gives identical output, so it reuses the finished steps too
    argv_two_workers = [a if a != "1" else "2" for a in argv]
    completed = subprocess.run([sys.executable, "-m", "amateur_drawings.cli.main", *argv_two_workers],
                               capture_output=True, text=True, cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    assert "reused finished steps: synth" in completed.stdout
    assert (out / "data" / "annotations.json").stat().st_mtime_ns == stamp


def test_shipped_configs_validate():
    from amateur_drawings.dataset_tools.quickstart import QuickstartConfig
    from amateur_drawings.segment.image_processing import SegmentationParams

    assert load_config(REPO / "configs" / "quickstart.yaml", QuickstartConfig).model == QuickstartConfig()
    assert load_config(REPO / "configs" / "paper_splits.yaml", QuickstartConfig).model.splits.pool_size == 2000
    assert load_config(REPO / "configs" / "segmentation" / "reference.yaml", SegmentationParams).model == \
        SegmentationParams.reference()
    assert load_config(REPO / "configs" / "segmentation" / "paper.yaml", SegmentationParams).model == \
        SegmentationParams.paper()


# --- first contact: the command list, bare commands, the help that names the work ------------------------------------
COMMANDS_SNAPSHOT = Path(__file__).with_name("cli_commands.txt")


def command_tree(parser, prefix="amateur-drawings") -> list[str]:
    """One line per command and subcommand, ``PREFIX NAME: help``, in the order `--help` lists them."""
    import argparse

    lines = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {choice.dest: choice.help for choice in action._choices_actions}
            for name, child in action.choices.items():
                lines.append(f"{prefix} {name}: {' '.join((helps.get(name) or '').split())}")
                lines += command_tree(child, f"{prefix} {name}")
    return lines


def test_the_command_list_matches_its_snapshot():
    """Every command and subcommand with its one-line help. A command added, renamed or re-described changes this
    list: rewrite the snapshot with `UPDATE_SNAPSHOTS=1 python -m pytest tests/amateur_drawings/test_cli.py` and
    read the diff."""
    from amateur_drawings.cli.main import build_parser

    tree = "\n".join(command_tree(build_parser())) + "\n"
    if os.environ.get("UPDATE_SNAPSHOTS"):
        COMMANDS_SNAPSHOT.write_text(tree, encoding="utf-8")
    assert tree == COMMANDS_SNAPSHOT.read_text(encoding="utf-8")


def test_the_description_names_the_work_and_a_bare_command_lists_its_commands(capsys):
    from amateur_drawings.cli.main import COMMANDS, build_parser

    description = build_parser().description
    for work in ("synthetic", "segment", "train", "export", "evaluate", "curate", "editor", "Label Studio",
                 "animate"):
        assert work in description, work
    assert main([]) == 2
    out = capsys.readouterr().out
    for command in COMMANDS:  # every command module's name appears in the list (eval is evaluate.py)
        name = {"evaluate": "eval"}.get(command.__name__.rsplit(".", 1)[-1], command.__name__.rsplit(".", 1)[-1])
        assert f"\n    {name} " in out, name
    assert "amateur-drawings quickstart" in out
    assert main(["data"]) == 2 and "validate" in capsys.readouterr().out


def test_bare_animate_names_every_input_and_the_default_models(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("AMATEUR_DRAWINGS_MODELS", str(tmp_path / "no_models"))
    assert main(["animate"]) == 1
    error = capsys.readouterr().err
    assert "--character" in error and "char1" in error and "--scene" in error and "--detector" in error
    assert "amateur-drawings models build" in error and str(tmp_path / "no_models") in error
    assert "not built yet" in error
    with pytest.raises(SystemExit):
        main(["animate", "--help"])
    assert "--scene" in capsys.readouterr().out


def help_text(argv, capsys) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--help"])
    assert exit_info.value.code == 0
    return " ".join(capsys.readouterr().out.split())


def test_filter_run_help_lists_the_input_keys_and_every_shipped_config(capsys):
    from filtering.config import InputConfig

    text = help_text(["filter", "run"], capsys)
    for key in InputConfig.model_fields:
        assert f"input.{key}" in text, key
    assert "work_dir" in text and "CPU-sized" in text
    for config in sorted((REPO / "configs" / "filter").glob("*.yaml")):
        assert f"configs/filter/{config.name}" in text, config.name


def test_models_build_help_gives_the_measured_duration(capsys):
    import re

    measured = re.search(r"\d+ min \d+ s", (REPO / "configs" / "models_build" / "default.yaml").read_text())
    assert measured, "configs/models_build/default.yaml states its measured duration"
    assert measured.group(0) in help_text(["models", "build"], capsys)


def test_next_steps_of_models_build_and_sweep(tmp_path, monkeypatch):
    from amateur_drawings.cli.models import next_step
    from amateur_drawings.cli.sweep import next_steps

    monkeypatch.setenv("AMATEUR_DRAWINGS_MODELS", str(tmp_path / "default"))
    assert next_step(tmp_path / "default") == "next: amateur-drawings animate PHOTO.jpg --motion zombie --out zombie.gif"
    other = next_step(tmp_path / "elsewhere")
    assert f"--detector {tmp_path / 'elsewhere' / 'detector.onnx'}" in other and "AMATEUR_DRAWINGS_MODELS=" in other
    lines = next_steps(Path("work_dirs/sweep_x")).splitlines()
    assert lines == ["next: amateur-drawings eval success-sweep work_dirs/sweep_x --workers 2   (animation success: "
                     "Table 2)", "then: amateur-drawings report work_dirs/sweep_x --out work_dirs/sweep_x/report.html"]
