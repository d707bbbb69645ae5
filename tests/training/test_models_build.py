"""models build: data -> splits -> detector and pose training -> ONNX export -> eval real, resumable; the default
models `animate PHOTO` finds."""

from __future__ import annotations

import json

import pytest

from amateur_drawings.cli.main import main
from amateur_drawings.errors import ConfigError
from amateur_drawings.sample_data import sample_character
from eval.real import evaluate_real  # what the CLI passes: training itself never imports eval
from training.models_build import DEFAULT_CONFIG, ModelsBuildConfig, build_models_file

TINY_DETECTOR = ["task.model.min_size=64", "task.model.max_size=96",
                 "task.model.trunk_width=8", "task.model.fpn_channels=16", "task.model.box_head_dim=32",
                 "task.model.mask_head_channels=8", "task.model.mask_head_layers=1",
                 "schedule.max_iterations=3", "schedule.warmup_iterations=1", "schedule.step_iterations=[2]",
                 "evaluation.interval_iterations=3", "checkpoint.interval_iterations=3"]
TINY_POSE = ["task.model.trunk_width=8", "task.model.deconv_channels=16", "data.batch_size=4",
             "schedule.max_iterations=3", "schedule.warmup_iterations=1", "schedule.step_iterations=[2]",
             "evaluation.interval_iterations=3", "checkpoint.interval_iterations=3"]


def tiny_overrides(detector=TINY_DETECTOR, pose=TINY_POSE) -> list[str]:
    return ["data.num_images=8", "data.val_images=2", "data.workers=1", "data.synth.photo.image_long_side_px=128",
            "device=cpu", "threads=1", f"detector.overrides={json.dumps(detector)}", f"pose.overrides={json.dumps(pose)}"]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("models")
    result = build_models_file(None, out, tiny_overrides(), progress=False, evaluate=evaluate_real)
    return out, result


def test_the_shipped_recipe_loads():
    from amateur_drawings.config import load_config

    config = load_config(DEFAULT_CONFIG, ModelsBuildConfig).model
    assert config.detector.config.endswith(".yaml") and config.pose.config.endswith(".yaml")


def test_a_build_exports_both_models_with_parity_and_scores_them_on_real_drawings(built):
    out, result = built
    for name in ("detector.onnx", "pose.onnx"):
        assert (out / name).is_file()
        assert json.loads((out / f"{name}.parity.json").read_text())["passed"]
    assert result["models"] == {"detector": out / "detector.onnx", "pose": out / "pose.onnx"}
    assert set(result["timings_s"]) == {"data", "splits", "detector", "pose", "export", "eval real"}
    summary = json.loads((out / "eval_real" / "summary.json").read_text())
    assert {r["character"] for r in summary["records"]} == {"char1", "char2", "char3"}
    assert (out / "config.resolved.yaml").is_file()
    steps = json.loads((out / "build.json").read_text())["steps"]
    assert {"splits", "detector", "pose", "export detector", "export pose", "eval real"} <= set(steps)


def test_the_command_ends_with_what_it_wrote_and_the_animate_command(built, capsys):
    out, _ = built  # the same recipe: every step is done, so the command only reports
    assert main(["models", "build", str(out), "--no-progress", "--set", *tiny_overrides()]) == 0
    printed = capsys.readouterr().out
    assert f"wrote {out / 'detector.onnx'} and {out / 'pose.onnx'}" in printed
    assert f"next: amateur-drawings animate PHOTO.jpg --detector {out / 'detector.onnx'} --pose {out / 'pose.onnx'}" \
        in printed


def test_a_second_build_skips_finished_work_and_a_changed_recipe_retrains(built):
    out, _ = built
    before = {name: (out / name).stat().st_mtime_ns for name in ("detector.onnx", "pose.onnx")}
    metrics = (out / "work" / "pose" / "metrics.jsonl").read_text()
    build_models_file(None, out, tiny_overrides(), progress=False)
    assert {name: (out / name).stat().st_mtime_ns for name in before} == before
    assert (out / "work" / "pose" / "metrics.jsonl").read_text() == metrics
    # One more pose iteration: the pose run and its export are redone, the detector is not.
    longer = [o.replace("schedule.max_iterations=3", "schedule.max_iterations=4") for o in TINY_POSE]
    build_models_file(None, out, tiny_overrides(pose=longer), progress=False)
    assert (out / "detector.onnx").stat().st_mtime_ns == before["detector.onnx"]
    assert (out / "pose.onnx").stat().st_mtime_ns != before["pose.onnx"]
    iterations = [json.loads(line).get("iteration") for line in
                  (out / "work" / "pose" / "metrics.jsonl").read_text().splitlines()]
    assert max(i for i in iterations if i is not None) >= 4


def test_animate_photo_uses_the_default_models_or_says_how_to_build_them(built, tmp_path, monkeypatch, capsys):
    out, _ = built
    photo = str(sample_character("char1") / "texture.png")
    monkeypatch.setenv("AMATEUR_DRAWINGS_MODELS", str(tmp_path / "empty"))
    assert main(["animate", photo, "--out", str(tmp_path / "a.gif"), "--max-frames", "2"]) == 1
    error = capsys.readouterr().err
    assert "models build" in error and str(tmp_path / "empty") in error
    monkeypatch.setenv("AMATEUR_DRAWINGS_MODELS", str(out))
    code = main(["animate", photo, "--out", str(tmp_path / "a.gif"), "--max-frames", "2", "--json"])
    captured = capsys.readouterr()
    # Untrained tiny models: the animation either succeeds or fails with the pipeline's own one-line reason,
    # never with the missing-models message.
    assert "models build" not in captured.err
    assert code == 0 and (tmp_path / "a.gif").is_file() or code == 1 and captured.err.startswith("error:")


def test_bad_build_configs_fail_at_load_with_the_field(tmp_path):
    with pytest.raises(ConfigError, match="num_image"):
        build_models_file(None, tmp_path, ["data.num_image=3"], progress=False)
    with pytest.raises(ConfigError, match="val_images"):
        build_models_file(None, tmp_path, ["data.num_images=4", "data.val_images=4", "data.workers=1",
                                           "data.synth.photo.image_long_side_px=96"], progress=False)
    with pytest.raises(ConfigError, match="image_long_side_px"):
        build_models_file(None, tmp_path, ["data.synth.photo.image_long_side_px=1"], progress=False)


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="the machine has a GPU")
def test_device_cuda_without_a_gpu_is_a_one_line_error(tmp_path, capsys):
    assert main(["models", "build", str(tmp_path / "out"), "--device", "cuda", "--set", "data.num_images=4",
                 "data.val_images=2"]) == 1
    assert "device cuda, but torch sees no CUDA device" in capsys.readouterr().err
    assert not (tmp_path / "out" / "work").exists()


def _children(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (Linux /proc)."""
    from pathlib import Path

    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    import os

    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    from pathlib import Path

    state = Path(f"/proc/{pid}/stat")
    return state.exists() and state.read_text().rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.skipif(not __import__("sys").platform.startswith("linux"), reason="reads /proc")
def test_kill_pid_of_the_build_stops_the_pose_trainer_too(tmp_path):
    """`kill PID` of the build (SIGTERM to its process only, not Ctrl-C's process group) used to leave the spawned
    pose trainer training on for ~70 s; now it dies with the build."""
    import os
    import signal
    import subprocess
    import sys
    import time

    long_pose = [item.replace("schedule.max_iterations=3", "schedule.max_iterations=100000") for item in TINY_POSE]
    long_detector = [item.replace("schedule.max_iterations=3", "schedule.max_iterations=100000")
                     for item in TINY_DETECTOR]
    command = [sys.executable, "-m", "amateur_drawings.cli.main", "models", "build", str(tmp_path / "out"),
               "--no-progress", "--set", *tiny_overrides(long_detector, long_pose), "evaluate_sample_characters=false"]
    build = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                             start_new_session=True)  # its own group: only the build gets the signal
    try:
        deadline, trainer = time.monotonic() + 240, None
        while time.monotonic() < deadline and trainer is None:
            time.sleep(0.5)
            assert build.poll() is None, build.stderr.read()
            for child in _children(build.pid):
                command_line = open(f"/proc/{child}/cmdline", "rb").read()
                if b"spawn_main" in command_line and (tmp_path / "out" / "work" / "pose" / "train_log.csv").exists():
                    trainer = child
        assert trainer is not None, "the pose trainer never started"
        os.kill(build.pid, signal.SIGTERM)
        build.wait(timeout=30)
        deadline = time.monotonic() + 15
        while _alive(trainer) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not _alive(trainer), "the pose trainer outlived the build"
    finally:  # never leave a trainer behind, even when the check fails
        try:
            os.killpg(build.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
