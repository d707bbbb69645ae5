import os
import stat

import pytest

from amateur_drawings.util.fileio import append_jsonl, atomic_path, atomic_write_json, atomic_write_text


def test_atomic_write_replaces_and_keeps_normal_permissions(tmp_path):
    target = tmp_path / "out" / "a.json"
    atomic_write_json(target, {"a": 1})
    atomic_write_text(target, '{"a": 2}')
    assert target.read_text() == '{"a": 2}'
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask
    assert [p.name for p in target.parent.iterdir()] == ["a.json"]


def test_failed_write_leaves_the_old_file_and_no_temp(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_append_jsonl_appends_lines(tmp_path):
    path = tmp_path / "log.jsonl"
    append_jsonl(path, {"i": 1})
    append_jsonl(path, {"i": 2})
    assert path.read_text().splitlines() == ['{"i": 1}', '{"i": 2}']


def _dead_pid() -> int:
    import subprocess

    child = subprocess.Popen(["true"])
    child.wait()
    return child.pid


def test_a_big_folder_is_scanned_for_leftovers_once_not_on_every_write(tmp_path, monkeypatch):
    """Writing N files into one folder scanned the folder on every write (N² work); a big folder is scanned once
    (until the scan is STALE_SCAN_SECONDS old) and the leftovers that scan found are still removed when stale."""
    from amateur_drawings.util import fileio

    monkeypatch.setattr(fileio, "BIG_FOLDER_ENTRIES", 5)
    monkeypatch.setattr(fileio, "_BIG_FOLDER_TEMPORARIES", {})
    for i in range(10):
        (tmp_path / f"old{i}.jpg").write_bytes(b"x")
    dead = tmp_path / f".a.{_dead_pid()}-abc.tmp.jpg"
    dead.write_bytes(b"killed writer")
    import subprocess

    live_writer = subprocess.Popen(["sleep", "60"])
    live = tmp_path / f".b.{live_writer.pid}-abc.tmp.jpg"
    live.write_bytes(b"live writer")
    scans = []
    real_scandir = os.scandir
    monkeypatch.setattr(fileio.os, "scandir", lambda folder: scans.append(folder) or real_scandir(folder))
    try:
        fileio.atomic_write_bytes(tmp_path / "a.jpg", b"a")
        assert not dead.exists()  # the killed writer's leftover goes at the first write of its file
        for i in range(20):
            fileio.atomic_write_bytes(tmp_path / f"new{i}.jpg", b"n")
        fileio.atomic_write_bytes(tmp_path / "b.jpg", b"b")
        assert live.exists()  # a live writer's file stays
        assert len(scans) == 1  # 22 writes, one scan
    finally:
        live_writer.kill()
        live_writer.wait()
    fileio.atomic_write_bytes(tmp_path / "b.jpg", b"b")
    assert not live.exists() and len(scans) == 1  # once that writer is gone, its file goes, found by the one scan
    later = tmp_path / f".c.{_dead_pid()}-abc.tmp.jpg"  # left after the scan: found by the next one
    later.write_bytes(b"killed later")
    fileio.atomic_write_bytes(tmp_path / "c.jpg", b"c")
    assert later.exists()
    monkeypatch.setattr(fileio, "STALE_SCAN_SECONDS", 0.0)
    fileio.atomic_write_bytes(tmp_path / "c.jpg", b"c")
    assert not later.exists() and len(scans) == 2
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_a_small_folder_is_scanned_on_every_write(tmp_path, monkeypatch):
    from amateur_drawings.util import fileio

    monkeypatch.setattr(fileio, "_BIG_FOLDER_TEMPORARIES", {})
    fileio.atomic_write_bytes(tmp_path / "a.jpg", b"a")
    later = tmp_path / f".a.{_dead_pid()}-abc.tmp.jpg"
    later.write_bytes(b"killed writer")
    fileio.atomic_write_bytes(tmp_path / "a.jpg", b"a")
    assert not later.exists() and fileio._BIG_FOLDER_TEMPORARIES == {}


def test_guards_nest_and_each_forgets_its_inputs_when_it_ends(tmp_path):
    """An inner guard adds to the outer one's inputs (and output options) while it lasts; when it ends the outer
    one's stand as they were, files noted inside it included; outside every guard nothing is refused."""
    from amateur_drawings.errors import OutputError
    from amateur_drawings.util.fileio import atomic_write_text, guard_inputs, read_json_file

    outer_file, inner_file = tmp_path / "outer.txt", tmp_path / "inner.txt"
    folder = tmp_path / "folder"
    folder.mkdir()
    (folder / "read.json").write_text("{}")
    for path in (outer_file, inner_file):
        path.write_text("x")
    with guard_inputs([outer_file], [("--out", tmp_path)]):
        with guard_inputs([inner_file, folder], [("--report", folder)]):
            read_json_file(folder / "read.json")
            for path, option in ((outer_file, "--out"), (inner_file, "--out"), (folder / "read.json", "--report")):
                with pytest.raises(OutputError, match=f"^{option} "):
                    atomic_write_text(path, "y")
        with pytest.raises(OutputError):
            atomic_write_text(outer_file, "y")
        atomic_write_text(inner_file, "inner, written")
        atomic_write_text(folder / "read.json", "[]")
    atomic_write_text(outer_file, "outer, written")
    assert [path.read_text() for path in (outer_file, inner_file, folder / "read.json")] == [
        "outer, written", "inner, written", "[]"]


def test_a_write_journal_above_the_json_limit_is_not_read(tmp_path, monkeypatch):
    """A folder's write journal (``write_files_together``) larger than ``MAX_JSON_FILE_BYTES`` is not ours (ours
    list a few names): it is left as it is, unread, like any journal that does not parse."""
    from pathlib import Path

    from amateur_drawings.safety.limits import MAX_JSON_FILE_BYTES
    from amateur_drawings.util.fileio import JOURNAL_FILE, finish_pending_writes

    journal = tmp_path / JOURNAL_FILE
    journal.write_text('{"replace": {}}')
    os.truncate(journal, MAX_JSON_FILE_BYTES + 1)
    monkeypatch.setattr(Path, "read_text", lambda self, *args, **kwargs: pytest.fail(f"read {self}"))
    finish_pending_writes(tmp_path)
    assert journal.stat().st_size == MAX_JSON_FILE_BYTES + 1
