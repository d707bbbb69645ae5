"""The one atomic-write helper: outputs appear complete or not at all (temp file in the same folder + rename); and
:func:`write_files_together`, the same for several files of one folder (a character's texture, mask and config)."""

from __future__ import annotations

import contextlib
import glob
import json
import os
import re
import tempfile
import time
from pathlib import Path
from typing import Any, Iterator


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it is renamed over ``path``.

    Use it for writers that want a file name (``cv2.imwrite``, ``PIL.Image.save``). The temporary name keeps the
    final suffix (or ``suffix``) so that format-by-extension writers still work.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix if suffix is None else suffix
    remove_stale_temporaries(path, suffix)
    # The writer's pid is in the name, so a later writer can tell a killed writer's leftover from a live one's file.
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.stem}.{os.getpid()}-", suffix=f".tmp{suffix}", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    # mkstemp creates 0600; give the output the permissions a plain open() would (0666 minus the umask).
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def remove_stale_temporaries(path: str | os.PathLike, suffix: str | None = None) -> list[Path]:
    """Delete the temporary files that killed writers of ``path`` left beside it (their pid is no longer alive;
    a live writer's file is kept); returns what was deleted. :func:`atomic_path` calls it before each write, so
    a rerun cleans up after a ``kill -9``."""
    path = Path(path)
    suffix = path.suffix if suffix is None else suffix
    pattern = re.compile(rf"^\.{re.escape(path.stem)}\.(\d+)-[^/]*\.tmp{re.escape(suffix)}$")
    # Names from before the pid was in them (mkstemp's 8 random characters): stale once an hour old.
    unnamed = re.compile(rf"^\.{re.escape(path.stem)}\.[a-z0-9_]{{8}}\.tmp{re.escape(suffix)}$")
    removed = []
    with contextlib.suppress(OSError):
        for candidate in path.parent.glob(f".{glob.escape(path.stem)}.*.tmp{glob.escape(suffix)}"):
            match = pattern.match(candidate.name)
            stale = (match is not None and int(match.group(1)) != os.getpid() and not _alive(int(match.group(1)))) \
                or (unnamed.match(candidate.name) is not None and time.time() - candidate.stat().st_mtime > 3600)
            if stale:
                with contextlib.suppress(FileNotFoundError):
                    candidate.unlink()
                    removed.append(candidate)
    return removed


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically and return the path."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically and return the path."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, obj: Any, indent: int | None = None) -> Path:
    """Serialise ``obj`` as JSON to ``path`` atomically and return the path."""
    return atomic_write_text(path, json.dumps(obj, indent=indent, ensure_ascii=False, allow_nan=False))


def append_jsonl(path: str | os.PathLike, record: dict) -> None:
    """Append one JSON line and flush it to disk (used for logs and review decisions, which only grow)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", encoding="utf-8") as handle:
        handle.write(json.dumps(record, ensure_ascii=False) + "\n")
        handle.flush()
        os.fsync(handle.fileno())


#: The journal of a multi-file write (:func:`write_files_together`): present only between the moment every new file
#: is complete on disk and the moment every one has replaced its target.
JOURNAL_FILE = ".write_files_together.json"


def write_files_together(folder: str | os.PathLike, contents: dict[str, bytes]) -> Path:
    """Replace the files ``contents`` names (plain names inside ``folder``) all or none, even after ``kill -9``.

    Each new file is written and flushed beside its target under a temporary name; then a journal listing them is
    written atomically (the commit point); then each replaces its target and the journal goes. A reader that calls
    :func:`finish_pending_writes` first (``load_character`` does) completes a committed write a killed writer left
    half-renamed, and drops the temporary files of one killed before its commit: it sees the old files or the new
    ones, never a mix."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    finish_pending_writes(folder)
    for name in contents:
        if Path(name).name != name or name in ("", ".", "..", JOURNAL_FILE):
            raise ValueError(f"write_files_together: {name!r} is not a plain file name")
    temporaries: dict[str, str] = {}
    try:
        for name, data in contents.items():
            fd, tmp_name = tempfile.mkstemp(prefix=f".{name}.{os.getpid()}-", suffix=".together.tmp", dir=folder)
            temporaries[name] = Path(tmp_name).name
            with os.fdopen(fd, "wb") as handle:
                handle.write(data)
                handle.flush()
                os.fsync(handle.fileno())
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp_name, 0o666 & ~umask)
        atomic_write_json(folder / JOURNAL_FILE, {"replace": temporaries})
    except BaseException:
        for tmp_name in temporaries.values():
            with contextlib.suppress(FileNotFoundError):
                (folder / tmp_name).unlink()
        raise
    _fsync_folder(folder)
    finish_pending_writes(folder)
    return folder


def finish_pending_writes(folder: str | os.PathLike) -> None:
    """Complete the committed multi-file write a killed writer left in ``folder`` (its journal), and delete the
    temporary files of writers killed before their commit (their pid no longer alive). Nothing to do, nothing
    written: a read-only folder reads as it is."""
    folder = Path(folder)
    journal = folder / JOURNAL_FILE
    if journal.is_file():
        try:
            pending = json.loads(journal.read_text(encoding="utf-8"))["replace"]
            items = [(str(name), str(tmp)) for name, tmp in pending.items()]
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            items = None  # a journal is written atomically: an unreadable one is not ours
        if items is not None:
            for name, tmp_name in items:
                if Path(name).name != name or Path(tmp_name).name != tmp_name:
                    continue
                with contextlib.suppress(FileNotFoundError):  # already moved by the writer or an earlier reader
                    os.replace(folder / tmp_name, folder / name)
            _fsync_folder(folder)
            with contextlib.suppress(FileNotFoundError):
                journal.unlink()
    pattern = re.compile(r"^\..+\.(\d+)-[^/]*\.together\.tmp$")
    with contextlib.suppress(OSError):
        for candidate in folder.glob(".*.together.tmp"):
            match = pattern.match(candidate.name)
            if match is not None and int(match.group(1)) != os.getpid() and not _alive(int(match.group(1))):
                if not journal.is_file():
                    with contextlib.suppress(FileNotFoundError):
                        candidate.unlink()


def _fsync_folder(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
