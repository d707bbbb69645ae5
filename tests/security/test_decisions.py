"""Defects 4 and 5 of issue 13: decision imports are transactional, repair a torn log, refuse another dataset's
export and report conflicting duplicates."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from amateur_drawings.dataset_tools.clean_pool import finalize_clean_pool, import_clean_decisions, write_clean_review
from amateur_drawings.review import DecisionError, choice_checker, import_decisions, read_decision_log

REPO = Path(__file__).resolve().parents[2]
NUM_DECISIONS = 3000

_CHILD = """
import os, sys, time
from amateur_drawings.review import choice_checker, import_decisions
export, log, started = sys.argv[1:4]
real_fsync = os.fsync
def fsync_then_hang(fd):  # the first write reaches the disk, then the process is killed
    real_fsync(fd)
    open(started, "w").close()
    time.sleep(120)
os.fsync = fsync_then_hang
check = choice_checker("image_id", range(%d), ("accept", "reject"), "an image", reasons=("r",), needs_reason="reject")
import_decisions(export, kind="clean", run_id="run", what="review", id_field="review_id", key_name="image_id",
                 check=check, log_path=log)
""" % NUM_DECISIONS


def _import(export: Path, log: Path) -> int:
    check = choice_checker("image_id", range(NUM_DECISIONS), ("accept", "reject"), "an image", reasons=("r",),
                           needs_reason="reject")
    return import_decisions(export, kind="clean", run_id="run", what="review", id_field="review_id",
                            key_name="image_id", check=check, log_path=log)


def _write_export(path: Path, decisions: list[dict], **fields) -> Path:
    path.write_text(json.dumps({"kind": "clean_decisions", "run_id": "run", "batch": 0, "decisions": decisions,
                                **fields}))
    return path


def test_a_kill_during_import_loses_no_decision(tmp_path):
    export = _write_export(tmp_path / "export.json", [
        {"image_id": i, "decision": "accept" if i % 3 else "reject", "reasons": [] if i % 3 else ["r"]}
        for i in range(NUM_DECISIONS)])
    log, started = tmp_path / "review" / "decisions.jsonl", tmp_path / "started"
    log.parent.mkdir()
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(export), str(log), str(started)], cwd=REPO)
    deadline = time.monotonic() + 60
    while not started.exists():
        assert child.poll() is None and time.monotonic() < deadline, "the import never reached the disk"
        time.sleep(0.01)
    child.send_signal(signal.SIGKILL)
    child.wait()
    leftovers = list(log.parent.glob(".*tmp*"))
    assert _import(export, log) == NUM_DECISIONS  # the rerun imports everything the killed run did not finish
    assert len(read_decision_log(log, "review_id", "run", "image_id")) == NUM_DECISIONS
    assert _import(export, log) == 0  # and importing again adds nothing
    assert not any(path.exists() for path in leftovers)  # the killed writer's temporary file is gone


def test_a_torn_last_line_is_reported_and_repaired(tmp_path, caplog):
    log = tmp_path / "decisions.jsonl"
    first = _write_export(tmp_path / "first.json", [{"image_id": 1, "decision": "accept", "reasons": []}])
    assert _import(first, log) == 1
    with open(log, "a", encoding="utf-8") as handle:
        handle.write('{"review_id": "run", "batch": 0, "image_id": 2, "deci')  # a writer killed mid-line
    assert set(read_decision_log(log, "review_id", "run", "image_id")) == {1}
    assert "torn last line" in caplog.text
    second = _write_export(tmp_path / "second.json", [{"image_id": 2, "decision": "accept", "reasons": []}])
    assert _import(second, log) == 1
    lines = log.read_text().splitlines()
    assert [json.loads(line)["image_id"] for line in lines] == [1, 2]  # repaired: every line parses
    log.write_text(log.read_text() + "not json\n" + lines[0] + "\n")
    with pytest.raises(DecisionError, match=r"decisions.jsonl:3: not a JSON object line"):
        _import(first, log)


def test_conflicting_duplicates_in_one_export_are_reported(tmp_path):
    log = tmp_path / "decisions.jsonl"
    export = _write_export(tmp_path / "dup.json", [
        {"image_id": 5, "decision": "accept", "reasons": []}, {"image_id": 6, "decision": "accept", "reasons": []},
        {"image_id": 5, "decision": "reject", "reasons": ["r"]}])
    with pytest.raises(DecisionError, match=r"(?s)dup.json: 1 conflicting duplicate.*decisions\[0\] and decisions\[2\] "
                                            r"both decide image_id 5"):
        _import(export, log)
    assert not log.exists()
    same = _write_export(tmp_path / "same.json", [{"image_id": 5, "decision": "accept", "reasons": []}] * 2)
    assert _import(same, log) == 1


@pytest.fixture(scope="module")
def two_datasets(tmp_path_factory) -> list[dict]:
    """Two synthetic datasets with the same image ids (and file names) but different drawings."""
    from amateur_drawings.coco import load_coco
    from amateur_drawings.synth import SynthConfig, write_dataset

    root = tmp_path_factory.mktemp("two")
    config = SynthConfig.model_validate({"photo": {"image_long_side_px": 64}})
    datasets = []
    for seed in (0, 1):
        annotations = write_dataset(root / f"data_{seed}", 4, seed=seed, config=config, noisy=False, progress=False)
        datasets.append({"dataset": load_coco(annotations), "images_dir": root / f"data_{seed}" / "images"})
    assert datasets[0]["dataset"].image_ids == datasets[1]["dataset"].image_ids
    return datasets


def test_an_export_made_on_another_dataset_with_the_same_ids_is_refused(two_datasets, tmp_path):
    reviews = [write_clean_review(d["dataset"], d["images_dir"], tmp_path / f"review_{n}", tile_size=32)
               for n, d in enumerate(two_datasets)]
    assert reviews[0]["review_id"] != reviews[1]["review_id"]
    ids = two_datasets[0]["dataset"].image_ids
    decisions = [{"image_id": i, "decision": "accept", "reasons": []} for i in ids]
    foreign = tmp_path / "foreign.json"  # what dataset 1's page exports
    foreign.write_text(json.dumps({"kind": "clean_decisions", "run_id": reviews[1]["review_id"],
                                   "files_fingerprint": reviews[1]["files_fingerprint"], "decisions": decisions}))
    with pytest.raises(DecisionError, match=r"foreign.json: field 'run_id'"):
        import_clean_decisions(tmp_path / "review_0", [foreign])
    relabelled = tmp_path / "relabelled.json"  # the run id copied over, the dataset still the other one
    relabelled.write_text(json.dumps({"kind": "clean_decisions", "run_id": reviews[0]["review_id"],
                                      "files_fingerprint": reviews[1]["files_fingerprint"], "decisions": decisions}))
    with pytest.raises(DecisionError, match=r"relabelled.json: field 'files_fingerprint'"):
        import_clean_decisions(tmp_path / "review_0", [relabelled])
    assert finalize_clean_pool(tmp_path / "review_0")["decided"] == 0


def test_the_review_page_export_carries_the_dataset_fingerprint(two_datasets, tmp_path, browser_page,
                                                                 download_export):
    data = two_datasets[0]
    record = write_clean_review(data["dataset"], data["images_dir"], tmp_path / "review", tile_size=32)
    browser_page.goto((tmp_path / "review" / "batch_000.html").as_uri())
    export = download_export(browser_page, ["a"] * len(data["dataset"].image_ids), tmp_path / "export.json")
    assert json.loads(export.read_text())["files_fingerprint"] == record["files_fingerprint"]
    assert import_clean_decisions(tmp_path / "review", [export]) == len(data["dataset"].image_ids)


def test_imports_running_at_once_keep_every_decision(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    log = tmp_path / "decisions.jsonl"
    exports = [_write_export(tmp_path / f"export_{n}.json", [
        {"image_id": n * 300 + i, "decision": "accept", "reasons": []} for i in range(300)]) for n in range(8)]
    with ThreadPoolExecutor(8) as pool:
        assert sum(pool.map(lambda export: _import(export, log), exports)) == 2400
    assert len(read_decision_log(log, "review_id", "run", "image_id")) == 2400
