"""Importing exported review decisions into a JSON-lines log that only grows.

An export names its run (``run_id``); a file made for another run is refused before anything is appended. Every
appended record carries the export's fingerprint (``export_sha256``, a hash of the export's content), so importing
the same file twice appends nothing; the latest record per key wins when the log is read.
"""

from __future__ import annotations

import hashlib
import json
import os
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Iterable

from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.fileio import append_jsonl


class DecisionError(AmateurDrawingsError):
    """A decisions file is malformed, or belongs to another run."""


def read_export(path: str | os.PathLike, kind: str, run_id: str, what: str) -> dict:
    """Read an exported decisions file and check its kind and run."""
    try:
        with open(path, encoding="utf-8") as handle:
            export = json.load(handle)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise DecisionError(f"{path}: cannot read decisions: {error}") from None
    if not isinstance(export, dict) or export.get("kind") != f"{kind}_decisions":
        raise DecisionError(f"{path}: not a {kind} decisions export (kind {export.get('kind')!r})"
                            if isinstance(export, dict) else f"{path}: not a decisions export")
    if export.get("run_id") != run_id:
        raise DecisionError(f"{path}: decisions were made for {what} {export.get('run_id')!r}, not for "
                            f"{run_id!r}; they cannot be applied to another run (re-review this one's page)")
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


def decision_log_keys(log_path: str | os.PathLike, field: str) -> set:
    """Values of ``field`` over the records of a log (empty when there is no log yet)."""
    path = Path(log_path)
    if not path.exists():
        return set()
    values = set()
    with open(path, encoding="utf-8") as handle:
        for line in handle:
            if line.strip():
                values.add(json.loads(line).get(field))
    return values


def import_decisions(export_path: str | os.PathLike, *, kind: str, run_id: str, what: str, id_field: str,
                     key_name: str, check: Callable[[int, dict], dict], log_path: str | os.PathLike,
                     extra: dict | None = None) -> int:
    """Append an export's decisions to ``log_path``; returns how many were appended (0 for a file already imported).

    ``check(position, decision)`` validates one exported decision (raising :class:`DecisionError` with the file
    and the field) and returns the fields to record; ``id_field`` names the run in each record (``review_id``...).
    """
    export = read_export(export_path, kind, run_id, what)
    fingerprint = _fingerprint(export)
    records = []
    for position, decision in enumerate(export["decisions"]):
        try:
            fields = check(position, decision)
        except DecisionError as error:
            raise DecisionError(f"{export_path}: {error}") from None
        records.append({id_field: run_id, "batch": export.get("batch"), key_name: decision.get(key_name), **fields,
                        "reviewer": export.get("reviewer"), "exported_at": export.get("exported_at"),
                        "source": str(export_path), "export_sha256": fingerprint, "imported_at": _now(),
                        **(extra or {})})
    if fingerprint in decision_log_keys(log_path, "export_sha256"):
        return 0
    for record in records:
        append_jsonl(log_path, record)
    return len(records)


def read_decision_log(log_path: str | os.PathLike, id_field: str, run_id: str, key_field: str) -> dict[int, dict]:
    """The latest decision per key in a JSON-lines log; a line of another run is refused."""
    latest: dict[int, dict] = {}
    path = Path(log_path)
    if not path.exists():
        return latest
    with open(path, encoding="utf-8") as handle:
        for number, line in enumerate(handle, 1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError as error:
                raise DecisionError(f"{path}:{number}: not a JSON line ({error})") from None
            if record.get(id_field) != run_id:
                raise DecisionError(f"{path}:{number}: a decision for {id_field} {record.get(id_field)!r} in the "
                                    f"log of {run_id!r}; this log mixes runs")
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
