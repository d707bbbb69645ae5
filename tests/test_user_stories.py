"""The four user stories of docs/getting_started.md, run as written: each ```bash block under a
``<!-- story: NAME -->`` marker is executed line by line in a fresh folder laid out like the repository
(``configs/`` in place, nothing beside it), with only the scale shrunk by the ``--set`` overrides below. A story
whose commands stop working fails here."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from shell_blocks import shell_commands

REPO = Path(__file__).resolve().parents[1]
STORIES_PAGE = "docs/getting_started.md"
TINY_TRAINING = "['schedule.max_iterations=2', 'evaluation.interval_iterations=2', 'checkpoint.interval_iterations=2']"

#: (command prefix, extra arguments) appended to the stories' commands to make them tiny; nothing else changes.
SHRINK: dict[str, list[tuple[str, str]]] = {
    "reproduce": [
        ("amateur-drawings sweep configs/sweep/synthetic_cpu.yaml",
         f"--set synthetic.num_images=14 splits.val_size=4 splits.pool_size=10 sizes=[3,10] "
         f"\"tasks.detector.overrides={TINY_TRAINING}\" \"tasks.pose.overrides={TINY_TRAINING}\""),
    ],
    "export-animate": [
        ("amateur-drawings animate", "--max-frames 6"),
    ],
    "score-segmentation": [
        ("amateur-drawings synth runs/seg_data", "--num 5"),
    ],
    "curate": [
        ("amateur-drawings filter stream", "--num 30 --long-side-px 96"),
        ("amateur-drawings filter run", "--set embed.steps=2 embed.batch_size=8 embed.checkpoint_every_steps=2 "
                                        "embed.eval_every_steps=2 embed.augment.resolution_px=32 "
                                        "embed.cache_long_side_px=40 extract.pool_grid=1 cluster.num_clusters=3 "
                                        "cluster.neighbour_clusters=1 review.thumbnail_px=32"),
    ],
}


def story_commands(name: str) -> list[str]:
    """The commands of one story's block, continuation lines joined, a heredoc kept whole with its body."""
    text = (REPO / STORIES_PAGE).read_text(encoding="utf-8")
    match = re.search(rf"<!-- story: {re.escape(name)} -->\s*```bash\n(.*?)```", text, re.S)
    assert match, f"{STORIES_PAGE} has no story block {name!r}"
    return shell_commands(match.group(1))


def shrink(name: str, command: str) -> str:
    for prefix, extra in SHRINK.get(name, []):
        if command.startswith(prefix):
            without_comment = command.split("  #")[0].rstrip()
            return f"{without_comment} {extra}"
    return command


@pytest.fixture
def workspace(tmp_path):
    """``tmp/work`` with the repository's configs, like a fresh clone with nothing beside it."""
    work = tmp_path / "work"
    work.mkdir()
    (work / "configs").symlink_to(REPO / "configs")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
           "OMP_NUM_THREADS": "1"}
    return work, env


def run_story(name: str, work: Path, env: dict) -> list[str]:
    outputs = []
    for command in story_commands(name):
        command = shrink(name, command)
        completed = subprocess.run(["bash", "-c", "set -euo pipefail\n" + command], cwd=work, env=env,
                                   capture_output=True, text=True)
        assert completed.returncode == 0, f"story {name}: {command}\n{completed.stderr[-3000:]}"
        outputs.append(completed.stdout + completed.stderr)  # a command's next step may be on stderr (JSON stdout)
    return outputs


def test_story_blocks_parse():
    for name in SHRINK:
        commands = story_commands(name)
        assert commands and all(shlex.split(c.splitlines()[0])[0] in ("amateur-drawings", "cat") for c in commands)


def test_reproduce_then_export_and_animate_then_score_a_segmentation_method(workspace):
    work, env = workspace
    outputs = run_story("reproduce", work, env)
    # each long command ends with what it wrote and the next command (the story's own next line)
    assert "next: amateur-drawings eval success-sweep work_dirs/sweep_synthetic_cpu" in outputs[0]
    assert "next: amateur-drawings report work_dirs/sweep_synthetic_cpu" in outputs[1]
    assert "report:   work_dirs/sweep_synthetic_cpu/report.html" in outputs[2]
    sweep = work / "work_dirs" / "sweep_synthetic_cpu"
    report = (sweep / "report.md").read_text()
    assert "Table 1: mAP by training-set size" in report and "Success by failure reason" in report
    assert (sweep / "success" / "size_10" / "seed_0" / "success.json").is_file()

    run_story("export-animate", work, env)
    for name in ("models/detector.onnx", "models/pose.onnx", "zombie.gif", "jumping.mp4", "char1.gif",
                 "char1.mp4", "my_character/char_cfg.yaml"):
        assert (work / name).is_file(), name

    run_story("score-segmentation", work, env)
    summary = (work / "runs" / "seg_my_method" / "report.md").read_text()
    assert "my_method:segment" in summary
    assert (work / "runs" / "seg_maskrcnn" / "success.json").is_file()


def test_curate(workspace):
    work, env = workspace
    stream, run = run_story("curate", work, env)
    assert "next: amateur-drawings filter run configs/filter/stream_cpu.yaml" in stream
    assert "wrote runs/filter_stream3k/report.md" in run
    assert "review pages: runs/filter_stream3k/review/batch_000.html" in run
    assert "then amateur-drawings filter review-import configs/filter/stream_cpu.yaml" in run
    report = (work / "runs" / "filter_stream3k" / "report.md").read_text()
    assert "precision" in report.lower() and "recall" in report.lower()
