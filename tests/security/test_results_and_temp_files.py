"""Defect 7 of issue 13 (the rest): `eval map --results` checks result records like annotations, and temporary
files are removed on failure and cleaned after a killed run."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from amateur_drawings.cli.main import main
from amateur_drawings.util.fileio import atomic_path, atomic_write_json

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def ground_truth(write_coco, tiny_coco_dict) -> Path:
    return write_coco(tiny_coco_dict())


def _result(**changes) -> dict:
    return {"image_id": 1, "category_id": 1, "score": 0.9, "bbox": [60, 40, 80, 160], **changes}


def test_malformed_result_records_are_named_not_scored(ground_truth, tmp_path, capsys):
    results = tmp_path / "results.json"
    results.write_text(json.dumps([_result(bbox="60,40,80,160"), _result(score=float("nan")), _result(image_id=99),
                                   _result(score="high"), {"image_id": 1, "category_id": 1, "score": 0.5},
                                   _result(keypoints=[0] * 50), _result(segmentation=[[1, 2, 3]])]))
    assert main(["eval", "map", str(ground_truth), "--results", str(results), "--iou-types", "bbox"]) == 1
    err = capsys.readouterr().err
    for field in ("results[0].bbox", "results[1].score: not a finite number (nan)", "results[2].image_id: 99",
                  "results[3].score", "results[4]: no prediction", "results[5].keypoints: expected 51 numbers",
                  "results[6].segmentation: polygon 0"):
        assert f"{results}: {field}" in err, err
    assert "Traceback" not in err and "7 problem(s)" in err


@pytest.mark.parametrize("record, field", [(_result(bbox="60,40,80,160"), "results[0].bbox"),
                                           (_result(score=float("nan")), "results[0].score")])
def test_one_bad_field_is_an_error_not_a_traceback_or_a_score(ground_truth, tmp_path, capsys, record, field):
    results = tmp_path / "results.json"
    results.write_text(json.dumps([record]))
    out_json = tmp_path / "metrics.json"
    assert main(["eval", "map", str(ground_truth), "--results", str(results), "--iou-types", "bbox",
                 "--out", str(out_json)]) == 1
    assert f"{results}: {field}" in capsys.readouterr().err and not out_json.exists()


def test_well_formed_results_are_still_scored(ground_truth, tmp_path, capsys):
    results = tmp_path / "results.json"
    results.write_text(json.dumps([_result()]))
    assert main(["eval", "map", str(ground_truth), "--results", str(results), "--iou-types", "bbox"]) == 0
    assert "bbox" in capsys.readouterr().out


def test_a_failed_write_leaves_no_temporary_file(tmp_path):
    target = tmp_path / "report.json"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("the writer failed")
    assert list(tmp_path.iterdir()) == []


_KILLED_WRITER = """
import os, sys, time
from amateur_drawings.util.fileio import atomic_path
with atomic_path(sys.argv[1]) as tmp:
    tmp.write_bytes(b"x" * 1_000_000)
    open(sys.argv[2], "w").close()
    time.sleep(120)
"""


def test_a_killed_writers_temporary_file_is_cleaned_by_the_next_run(tmp_path, write_coco, tiny_coco_dict):
    annotations = write_coco(tiny_coco_dict())
    report = tmp_path / "out" / "annotations.validation.json"
    started = tmp_path / "started"
    child = subprocess.Popen([sys.executable, "-c", _KILLED_WRITER, str(report), str(started)], cwd=REPO)
    deadline = time.monotonic() + 60
    while not started.exists():
        assert child.poll() is None and time.monotonic() < deadline
        time.sleep(0.01)
    child.send_signal(signal.SIGKILL)
    child.wait()
    leftovers = list(report.parent.glob(".*.tmp*"))
    assert len(leftovers) == 1
    # Another live writer's temporary file beside it is left alone.
    other_writer = subprocess.Popen(["sleep", "60"])
    try:
        live = report.parent / f".annotations.validation.{other_writer.pid}-live.tmp.json"
        live.write_text("in progress")
        assert main(["data", "validate", str(annotations), "--report", str(report)]) == 0
        assert not leftovers[0].exists() and live.exists()
        assert json.loads(report.read_text())["valid"] is True
    finally:
        other_writer.kill()
        other_writer.wait()
    atomic_write_json(report, {})  # once that writer is gone, its leftover goes too
    assert not live.exists()


def test_an_old_style_leftover_is_cleaned_once_an_hour_old(tmp_path):
    import os

    target = tmp_path / "report.json"
    old, fresh = tmp_path / ".report.k3j_x9q2.tmp.json", tmp_path / ".report.a1b2c3d4.tmp.json"
    for leftover in (old, fresh):
        leftover.write_text("x")
    two_hours_earlier = old.stat().st_mtime - 7200
    os.utime(old, (two_hours_earlier, two_hours_earlier))
    atomic_write_json(target, {"ok": True})
    assert not old.exists() and fresh.exists() and json.loads(target.read_text()) == {"ok": True}
