"""Importing exported review decisions into a JSON-lines log.

An export names its run (``run_id``) and, where the caller gives one, the dataset it was made on
(``files_fingerprint``: a hash of the reviewed images' file names and sizes, so another dataset with the same
ids is told apart); a file made for another run or dataset is refused before anything is written, and so is an
export that decides one key twice in two different ways.

An import is one transaction: the log is rewritten atomically with all of the export's decisions added, each
carrying the export's fingerprint (``export_sha256``). A kill leaves the log as it was before or after, never
half-imported, so importing the same file again appends exactly what is missing (nothing, when it was imported).
A torn last line (a writer killed mid-line, by an older version or another tool) is reported and dropped on the
next import; any other bad line is an error naming the line. The latest record per key wins when the log is read.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Iterable, Iterator

from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.util.fileio import atomic_write_text, read_bounded_text, read_json_file

logger = logging.getLogger(__name__)


class DecisionError(AmateurDrawingsError):
    """A decisions file is malformed, or belongs to another run."""


def read_export(path: str | os.PathLike, kind: str, run_id: str, what: str) -> dict:
    """Read an exported decisions file and check its kind and run."""
    export = read_json_file(path, "decisions", DecisionError)
    if not isinstance(export, dict) or export.get("kind") != f"{kind}_decisions":
        raise DecisionError(f"{path}: not a {kind} decisions export (kind {export.get('kind')!r})"
                            if isinstance(export, dict) else f"{path}: not a decisions export")
    if export.get("run_id") != run_id:
        raise DecisionError(f"{path}: field 'run_id': decisions were made for {what} {export.get('run_id')!r}, "
                            f"not for {run_id!r}; they cannot be applied to another run or dataset (re-review this "
                            "one's page)")
    if not isinstance(export.get("decisions"), list):
        raise DecisionError(f"{path}: field 'decisions' must be a list")
    for position, decision in enumerate(export["decisions"]):
        if not isinstance(decision, dict):
            raise DecisionError(f"{path}: decisions[{position}] must be an object")
    return export


def _fingerprint(export: dict) -> str:
    return hashlib.sha256(json.dumps(export, sort_keys=True).encode("utf-8")).hexdigest()


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def read_log_records(log_path: str | os.PathLike) -> tuple[list[dict], bool]:
    """``(records, torn)``: every record of a JSON-lines log and whether its last line was torn (cut off before
    its newline by a killed writer; it is left out and logged). Any other unreadable line is a
    :class:`DecisionError` naming the line."""
    path = Path(log_path)
    if not path.exists():
        return [], False
    text = read_bounded_text(path, "the decision log", DecisionError)
    lines = text.split("\n")
    records, torn = [], False
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
            if not isinstance(record, dict):
                raise ValueError(f"a JSON {type(record).__name__}, not an object")
        except RecursionError:
            raise DecisionError(f"{path}:{number}: values nested too deeply") from None
        except ValueError as error:  # json.JSONDecodeError is a ValueError
            if number == len(lines) and not text.endswith("\n"):
                logger.warning("%s:%d: torn last line (a writer was killed mid-line); left out, and dropped from "
                               "the log at the next import", path, number)
                torn = True
                continue
            raise DecisionError(f"{path}:{number}: not a JSON object line ({error})") from None
        records.append(record)
    return records, torn


def decision_log_keys(log_path: str | os.PathLike, field: str) -> set:
    """Values of ``field`` over the records of a log (empty when there is no log yet)."""
    return {record.get(field) for record in read_log_records(log_path)[0]}


def _conflicts(export_path, decisions: list[dict], key_name: str) -> None:
    """Refuse an export that decides one key twice in two different ways (the page never writes one)."""
    first: dict = {}
    conflicts = []
    for position, decision in enumerate(decisions):
        key = decision.get(key_name)
        if not isinstance(key, (int, str)):
            continue
        if key in first and decisions[first[key]] != decision:
            conflicts.append(f"decisions[{first[key]}] and decisions[{position}] both decide {key_name} {key!r} "
                             f"differently ({_describe(decisions[first[key]])} / {_describe(decision)})")
        first.setdefault(key, position)
    if conflicts:
        shown = "\n  ".join(conflicts[:20]) + (f"\n  ... and {len(conflicts) - 20} more" if len(conflicts) > 20 else "")
        raise DecisionError(f"{export_path}: {len(conflicts)} conflicting duplicate decision(s); fix the export or "
                            f"re-export the page:\n  {shown}")


def _describe(decision: dict) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in decision.items())


def import_decisions(export_path: str | os.PathLike, *, kind: str, run_id: str, what: str, id_field: str,
                     key_name: str, check: Callable[[int, dict], dict], log_path: str | os.PathLike,
                     extra: dict | None = None, files_fingerprint: str | None = None) -> int:
    """Add an export's decisions to ``log_path`` in one atomic rewrite; returns how many were added (0 for a file
    already imported).

    ``check(position, decision)`` validates one exported decision (raising :class:`DecisionError` with the file
    and the field) and returns the fields to record; ``id_field`` names the run in each record (``review_id``...).
    ``files_fingerprint``: the dataset the run reviews; an export made on another (or without one) is refused.
    Identical duplicates in an export are recorded once; conflicting ones are an error listing them.
    """
    export = read_export(export_path, kind, run_id, what)
    if files_fingerprint is not None and export.get("files_fingerprint") != files_fingerprint:
        raise DecisionError(f"{export_path}: field 'files_fingerprint' is {export.get('files_fingerprint')!r}, but "
                            f"{what} {run_id!r} reviews a dataset with fingerprint {files_fingerprint!r} (file names "
                            "and sizes): these decisions were made on another dataset")
    _conflicts(export_path, export["decisions"], key_name)
    fingerprint = _fingerprint(export)
    records, seen = [], set()
    for position, decision in enumerate(export["decisions"]):
        try:
            fields = check(position, decision)
        except DecisionError as error:
            raise DecisionError(f"{export_path}: {error}") from None
        if decision.get(key_name) in seen:
            continue
        seen.add(decision.get(key_name))
        records.append({id_field: run_id, "batch": export.get("batch"), key_name: decision.get(key_name), **fields,
                        "reviewer": export.get("reviewer"), "exported_at": export.get("exported_at"),
                        "source": str(export_path), "export_sha256": fingerprint, "imported_at": _now(),
                        **({"files_fingerprint": files_fingerprint} if files_fingerprint is not None else {}),
                        **(extra or {})})
    with _locked(log_path):  # two imports at once must not both rewrite the log from the same old copy
        existing, torn = read_log_records(log_path)
        if any(record.get("export_sha256") == fingerprint for record in existing):
            if torn:
                _write_log(log_path, existing)
            return 0
        _write_log(log_path, existing + records)  # the export's hash lands with its decisions, all or nothing
    return len(records)


def _write_log(log_path: str | os.PathLike, records: list[dict]) -> None:
    atomic_write_text(log_path, "".join(json.dumps(record, ensure_ascii=False) + "\n" for record in records))


@contextlib.contextmanager
def _locked(log_path: str | os.PathLike) -> Iterator[None]:
    """An exclusive lock on ``LOG.lock`` beside the log (POSIX ``flock``; where there is none, no lock)."""
    try:
        import fcntl
    except ImportError:  # Windows: imports are not serialised
        yield
        return
    lock_path = Path(log_path).with_name(Path(log_path).name + ".lock")
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def read_decision_log(log_path: str | os.PathLike, id_field: str, run_id: str, key_field: str) -> dict[int, dict]:
    """The latest decision per key in a JSON-lines log; a line of another run is refused."""
    latest: dict[int, dict] = {}
    for number, record in enumerate(read_log_records(log_path)[0], 1):
        if record.get(id_field) != run_id:
            raise DecisionError(f"{log_path}: record {number}: a decision for {id_field} {record.get(id_field)!r} "
                                f"in the log of {run_id!r}; this log mixes runs")
        latest[int(record[key_field])] = record
    return latest


def choice_checker(key_name: str, valid_keys: Iterable[int], decisions: Iterable[str], what: str,
                   reasons: Iterable[str] = (), needs_reason: str | None = None,
                   stages: Iterable[str] = ()) -> Callable[[int, dict], dict]:
    """A ``check`` for :func:`import_decisions`: the key is one of ``valid_keys``, the decision one of
    ``decisions``; reasons known (and present when the decision is ``needs_reason``); stages all marked."""
    valid_keys, decisions, reasons, stages = set(valid_keys), tuple(decisions), tuple(reasons), tuple(stages)

    def check(position: int, decision: dict) -> dict:
        key = decision.get(key_name)
        if not isinstance(key, int) or key not in valid_keys:
            raise DecisionError(f"decisions[{position}].{key_name} = {key!r} is not {what}")
        value = decision.get("decision")
        if value not in decisions:
            raise DecisionError(f"decisions[{position}].decision = {value!r}; expected one of {decisions}")
        fields = {"decision": value}
        if reasons:
            chosen = decision.get("reasons") or []
            unknown = [r for r in chosen if r not in reasons] if isinstance(chosen, list) else [chosen]
            if unknown or (value == needs_reason and not chosen):
                raise DecisionError(f"decisions[{position}]: decision {value!r} with reasons {chosen!r}; expected "
                                    f"reasons from {reasons}" + (f" (at least one for {needs_reason!r})"
                                                                 if needs_reason else ""))
            fields["reasons"] = list(chosen)
        if stages:
            marks = decision.get("stages")
            if not isinstance(marks, dict) or sorted(marks) != sorted(stages) or \
                    any(m not in ("pass", "fail") for m in marks.values()):
                raise DecisionError(f"decisions[{position}].stages = {marks!r}; expected 'pass' or 'fail' for each "
                                    f"of {stages}")
            fields["stages"] = {name: marks[name] for name in stages}
        if "note" in decision:
            fields["note"] = str(decision.get("note") or "")
        return fields

    return check
