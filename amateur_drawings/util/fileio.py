"""The one atomic-write helper: outputs appear complete or not at all (temp file in the same folder + rename); and
:func:`write_files_together`, the same for several files of one folder (a character's texture, mask and config).

The reading side: :func:`read_bounded_bytes` and :func:`read_json_file`, the one way a whole JSON or XML file is
read (at most :data:`~amateur_drawings.safety.limits.MAX_JSON_FILE_BYTES`). And the check that no command writes
over its own input: within :func:`guard_inputs` (the CLI runs every command in one) each file named on the command
line and each file read through these readers is an input, and every write helper here refuses to replace one
(:func:`check_not_input`), naming the file and the output option it came from.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import re
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any, Iterable, Iterator

from amateur_drawings.errors import AmateurDrawingsError, OutputError
from amateur_drawings.safety.limits import MAX_JSON_FILE_BYTES
from amateur_drawings.safety.names import printable

# --- No command writes over its own input ----------------------------------------------------------------------

@dataclasses.dataclass(eq=False)  # one guard is one entry: compared by identity
class _Guard:
    """What the running command must not write over (see :func:`guard_inputs`)."""

    #: Its input files, by (device, inode) so that another spelling, a symlink or a hard link of one is the same
    #: file.
    inputs: dict[tuple[int, int], str] = dataclasses.field(default_factory=dict)
    #: The input folders named on its command line (real paths): a file read from under one is an input too.
    folders: list[str] = dataclasses.field(default_factory=list)
    #: Its output options: (how the option is written, e.g. ``--out``; the path it names).
    outputs: list[tuple[str, str]] = dataclasses.field(default_factory=list)

    def note(self, path: str | os.PathLike) -> None:
        try:
            stat = os.stat(path)
        except (OSError, ValueError):
            return
        if not os.path.isdir(path):
            self.inputs.setdefault((stat.st_dev, stat.st_ino), os.fspath(path))


#: The guards entered, innermost last (each holds its outer one's inputs too); empty outside :func:`guard_inputs`.
#: Module state, not a context variable: the threads a command starts (encoders, thread pools) write under its guard.
_GUARDS: list[_Guard] = []


def _current() -> _Guard | None:
    """The innermost guard, or None outside :func:`guard_inputs`."""
    return _GUARDS[-1] if _GUARDS else None


@contextlib.contextmanager
def guard_inputs(inputs: Iterable[str | os.PathLike], outputs: Iterable[tuple[str, str | os.PathLike]] = ()
                 ) -> Iterator[None]:
    """While inside, the files ``inputs`` names, and the files read through :func:`read_bounded_bytes` (or noted
    with :func:`note_input`) from under the folders it names, are the command's inputs: the write helpers refuse to
    replace any of them. Files a command keeps in its own output or work folder (a log it appends to, a state file
    it rewrites) are not inputs. ``outputs`` are the command's output options (``("--out", path)``), named in the
    refusal."""
    outer = _current() or _Guard()
    guard = _Guard(dict(outer.inputs), list(outer.folders),
                   outer.outputs + [(option, os.fspath(path)) for option, path in outputs])
    _GUARDS.append(guard)
    try:
        for path in inputs:
            if os.path.isdir(path):
                guard.folders.append(os.path.realpath(path))
            else:
                guard.note(path)
        yield
    finally:
        _GUARDS.remove(guard)


def note_input(path: str | os.PathLike) -> None:
    """Within :func:`guard_inputs`, mark the file ``path`` the command has read as one of its inputs when it lies
    under an input folder of the command line (no-op otherwise)."""
    guard = _current()
    if guard is None or not guard.folders:
        return
    real = os.path.realpath(path)
    if any(real.startswith(folder.rstrip(os.sep) + os.sep) for folder in guard.folders):
        guard.note(path)


def _output_option(path: str, outputs: list[tuple[str, str]]) -> tuple[str, str] | None:
    """The output option of ``outputs`` that ``path`` is under (the deepest one), as ``(option, its path)``."""
    target = os.path.abspath(path)
    best = None
    for option, named in outputs:
        folder = os.path.abspath(named)
        if (target == folder or target.startswith(folder.rstrip(os.sep) + os.sep)) and (
                best is None or len(folder) > len(os.path.abspath(best[1]))):
            best = (option, named)
    return best


def check_not_input(path: str | os.PathLike) -> None:
    """Refuse (:class:`OutputError`, one line naming the file and the option) to write ``path`` when it is an
    input of the running command (see :func:`guard_inputs`); nothing to check outside one."""
    guard = _current()
    if guard is None or not guard.inputs:
        return
    try:
        stat = os.stat(path)
    except (OSError, ValueError):
        return
    source = guard.inputs.get((stat.st_dev, stat.st_ino))
    if source is None:
        return
    path = os.fspath(path)
    option = _output_option(path, guard.outputs)
    if option is None:
        where = f"{printable(path)}: is"
    elif os.path.abspath(option[1]) == os.path.abspath(path):
        where = f"{option[0]} {printable(path)}: is"
    else:
        where = f"{option[0]} {printable(option[1])}: would write {printable(path)}, which is"
    raise OutputError(f"{where} the input {printable(source)}; write to another "
                      f"{'folder' if option is not None and os.path.isdir(option[1]) else 'file'} (a command never "
                      f"writes over its input)")


# --- Bounded readers --------------------------------------------------------------------------------------------


def read_bounded_bytes(path: str | os.PathLike, what: str = "file",
                       error: type[AmateurDrawingsError] = AmateurDrawingsError,
                       limit: int = MAX_JSON_FILE_BYTES) -> bytes:
    """The bytes of ``path``, at most ``limit`` of them (checked before reading, and while reading, for a file that
    grows or a device); else one ``error`` line naming the file (``what`` it is) and the limit."""
    try:
        with open(path, "rb") as handle:
            size = os.fstat(handle.fileno()).st_size
            if size > limit:
                raise error(f"{printable(path)}: {what} of {size:,} bytes is above the limit of {limit:,} bytes")
            data = handle.read(limit + 1)
    except FileNotFoundError:
        raise error(f"{printable(path)}: {what} not found") from None
    except OSError as problem:
        raise error(f"{printable(path)}: cannot read {what}: {problem.strerror or problem}") from None
    if len(data) > limit:
        raise error(f"{printable(path)}: {what} is above the limit of {limit:,} bytes")
    note_input(path)
    return data


def read_bounded_text(path: str | os.PathLike, what: str = "file",
                      error: type[AmateurDrawingsError] = AmateurDrawingsError,
                      limit: int = MAX_JSON_FILE_BYTES) -> str:
    """:func:`read_bounded_bytes` decoded as UTF-8 (one ``error`` line otherwise)."""
    data = read_bounded_bytes(path, what, error, limit)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as problem:
        raise error(f"{printable(path)}: cannot read {what}: not UTF-8 text ({problem.reason} at byte "
                    f"{problem.start})") from None


def read_json_file(path: str | os.PathLike, what: str = "JSON file",
                   error: type[AmateurDrawingsError] = AmateurDrawingsError,
                   limit: int = MAX_JSON_FILE_BYTES) -> Any:
    """The one way a whole JSON file is read: the parsed value of ``path`` (at most ``limit`` bytes), or one
    ``error`` line naming the file: missing, too large, not UTF-8, not JSON, or nested too deeply."""
    text = read_bounded_text(path, what, error, limit)
    try:
        return json.loads(text)
    except RecursionError:
        raise error(f"{printable(path)}: cannot read {what}: values nested too deeply") from None
    except ValueError as problem:  # json.JSONDecodeError; an integer of over 4,300 digits (int's own limit)
        raise error(f"{printable(path)}: cannot read {what}: {problem}") from None


# --- Writing ----------------------------------------------------------------------------------------------------


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it is renamed over ``path``.

    Use it for writers that want a file name (``cv2.imwrite``, ``PIL.Image.save``). The temporary name keeps the
    final suffix (or ``suffix``) so that format-by-extension writers still work.
    """
    path = Path(path)
    check_not_input(path)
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


#: A folder of more than this many entries is scanned for killed writers' temporary files at most once every
#: :data:`STALE_SCAN_SECONDS` by a process, which in between checks the temporary files that scan found: a scan on
#: every write made writing N files into one folder cost N² (17 ms of CPU a scan at 20,000 entries, 35 ms an image
#: for the upload stream's writer at 10,000 uploads). A smaller folder is scanned on every write. What a writer
#: killed after the scan leaves in a big folder goes at the next scan or the next run.
BIG_FOLDER_ENTRIES = 1024
STALE_SCAN_SECONDS = 60.0
#: folder -> (when it was scanned, the temporary files' names it held); big folders only.
_BIG_FOLDER_TEMPORARIES: dict[str, tuple[float, list[str]]] = {}


def _temporary_names(folder: Path) -> list[str]:
    """The names of the temporary files (``.NAME.*.tmp*``) in ``folder``: from a scan, or for a big folder scanned
    less than :data:`STALE_SCAN_SECONDS` ago, from that scan (the list itself, which the caller may shorten)."""
    key = os.fspath(folder)
    now = time.monotonic()
    cached = _BIG_FOLDER_TEMPORARIES.get(key)
    if cached is not None and now - cached[0] < STALE_SCAN_SECONDS:
        return cached[1]
    names, count = [], 0
    with os.scandir(folder) as entries:
        for entry in entries:
            count += 1
            if entry.name.startswith(".") and ".tmp" in entry.name:
                names.append(entry.name)
    if count > BIG_FOLDER_ENTRIES:
        _BIG_FOLDER_TEMPORARIES[key] = (now, names)
    else:
        _BIG_FOLDER_TEMPORARIES.pop(key, None)
    return names


def remove_stale_temporaries(path: str | os.PathLike, suffix: str | None = None) -> list[Path]:
    """Delete the temporary files that killed writers of ``path`` left beside it (their pid is no longer alive;
    a live writer's file is kept); returns what was deleted. :func:`atomic_path` calls it before each write, so
    a rerun cleans up after a ``kill -9`` (in a folder of more than :data:`BIG_FOLDER_ENTRIES` entries, from a
    scan at most :data:`STALE_SCAN_SECONDS` old)."""
    path = Path(path)
    suffix = path.suffix if suffix is None else suffix
    removed: list[Path] = []
    try:
        names = _temporary_names(path.parent)
    except OSError:
        return removed
    prefix, ending = f".{path.stem}.", f".tmp{suffix}"
    mine = [name for name in names if name.startswith(prefix) and name.endswith(ending)]
    if not mine:
        return removed
    pattern = re.compile(rf"^\.{re.escape(path.stem)}\.(\d+)-[^/]*\.tmp{re.escape(suffix)}$")
    # Names from before the pid was in them (mkstemp's 8 random characters): stale once an hour old.
    unnamed = re.compile(rf"^\.{re.escape(path.stem)}\.[a-z0-9_]{{8}}\.tmp{re.escape(suffix)}$")
    for name in mine:
        candidate = path.parent / name
        match = pattern.match(name)
        with contextlib.suppress(OSError):
            stale = (match is not None and int(match.group(1)) != os.getpid() and not _alive(int(match.group(1)))) \
                or (unnamed.match(name) is not None and time.time() - candidate.stat().st_mtime > 3600)
            if stale:
                candidate.unlink()
                removed.append(candidate)
        if not candidate.exists():  # removed, now or by someone else
            with contextlib.suppress(ValueError):
                names.remove(name)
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


def append_text(path: str | os.PathLike, text: str, sync: bool = True) -> None:
    """Append UTF-8 ``text`` to ``path`` (made when missing) and, with ``sync``, flush it to disk (logs and review
    decisions, which only grow; a training log's rows, one an iteration, are not synced)."""
    path = Path(path)
    check_not_input(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", encoding="utf-8") as handle:
        handle.write(text)
        if sync:
            handle.flush()
            os.fsync(handle.fileno())


def append_jsonl(path: str | os.PathLike, record: dict, sync: bool = True) -> None:
    """Append one JSON line (:func:`append_text`)."""
    append_text(path, json.dumps(record, ensure_ascii=False) + "\n", sync)


def copy_file(source: str | os.PathLike, target: str | os.PathLike) -> Path:
    """Copy the file ``source`` to ``target`` atomically and return the target."""
    with atomic_path(target) as tmp:
        shutil.copyfile(source, tmp)
    return Path(target)


def replace_file(source: str | os.PathLike, target: str | os.PathLike) -> Path:
    """Rename the file ``source`` to ``target`` (replacing it): neither may be an input of the running command."""
    check_not_input(source)
    check_not_input(target)
    os.replace(source, target)
    _fsync_folder(Path(target).parent)
    return Path(target)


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
        check_not_input(folder / name)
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
            if journal.stat().st_size > MAX_JSON_FILE_BYTES:  # not read through read_json_file: not an input
                raise ValueError("too large")
            pending = json.loads(journal.read_text(encoding="utf-8"))["replace"]
            items = [(str(name), str(tmp)) for name, tmp in pending.items()]
        except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError):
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
