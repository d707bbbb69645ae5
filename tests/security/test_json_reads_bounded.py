"""One bounded reader for JSON files: every JSON file the toolkit's code reads (a user's file, or a state file a user
can hand it: a stage record, a run's results, a part of a resumable job) goes through
``amateur_drawings.util.fileio.read_json_file`` or ``read_bounded_text`` (at most ``MAX_JSON_FILE_BYTES``, one line
naming the file otherwise). So no ``json.load(handle)`` outside ``util/fileio.py``; ``json.loads`` only of text
the bounded reader gave (in a function that calls it) or of a string that is not a file's, listed in
:data:`IN_MEMORY` with where it comes from. The COCO reader (``amateur_drawings/coco/io.py``) streams its file
with ``json.JSONDecoder`` and bounds each value itself (docs/safety.md)."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
FOLDERS = ("amateur_drawings", "training", "eval", "filtering")
FILEIO = "amateur_drawings/util/fileio.py"
BOUNDED_READERS = {"read_json_file", "read_bounded_text", "read_bounded_bytes"}
#: (file, function) -> where the string ``json.loads`` parses there comes from (not from a file read raw).
IN_MEMORY = {
    ("amateur_drawings/config/loader.py", "ResolvedConfig.tree"): "the resolved config's own tree, kept as JSON",
    ("amateur_drawings/annotate/cvat.py", "_cvat_side"): "an element's text of a CVAT file read by read_bounded_text",
    ("amateur_drawings/annotate/server.py", "_Handler._body"):
        "the editor's request body, its Content-Length checked against MAX_BODY_BYTES first",
    ("amateur_drawings/inference/metadata.py", "parse_metadata"): "an ONNX model's metadata value",
}
RAW_READS = {"read_text", "read_bytes", "read", "readline", "readlines"}


def _name(node: ast.AST) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        inner = _name(node.value)
        return f"{inner}.{node.attr}" if inner else node.attr
    return None


class _JsonReads(ast.NodeVisitor):
    """Per function (qualified name): its ``json.load`` / ``json.loads`` calls (line, call, whether the argument
    reads a file raw) and whether it calls a bounded reader."""

    def __init__(self):
        self.scope: list[str] = []
        self.calls: dict[str, list[tuple[int, str, bool]]] = {}
        self.bounded: set[str] = set()

    def _scoped(self, node):
        self.scope.append(node.name)
        self.generic_visit(node)
        self.scope.pop()

    visit_ClassDef = visit_FunctionDef = visit_AsyncFunctionDef = _scoped

    def visit_Call(self, node):
        where = ".".join(self.scope) or "<module>"
        name = _name(node.func) or ""
        if name.rsplit(".", 1)[-1] in BOUNDED_READERS:
            for depth in range(1, len(self.scope) + 1):  # a nested function's bounded read counts for its parents
                self.bounded.add(".".join(self.scope[:depth]))
        if name in ("json.load", "json.loads"):
            raw = any(isinstance(inner, ast.Call) and isinstance(inner.func, ast.Attribute)
                      and inner.func.attr in RAW_READS for argument in node.args for inner in ast.walk(argument))
            self.calls.setdefault(where, []).append((node.lineno, name, raw))
        self.generic_visit(node)


def _scan(source: str, name: str) -> tuple[list[str], set[str]]:
    """The unbounded JSON reads of one module, and the functions that call ``json.load(s)`` at all."""
    visitor = _JsonReads()
    visitor.visit(ast.parse(source, name))
    problems = []
    for where, calls in visitor.calls.items():
        for line, call, raw in calls:
            allowed = (name, where) in IN_MEMORY
            if call == "json.load" or (raw and not allowed) or (not allowed and where not in visitor.bounded):
                problems.append(f"{name}:{line} {where}: {call}")
    return problems, set(visitor.calls)


def test_every_json_file_is_read_through_the_bounded_reader():
    problems, seen = [], set()
    for folder in FOLDERS:
        for path in sorted((REPO / folder).rglob("*.py")):
            name = str(path.relative_to(REPO))
            if name != FILEIO:
                found, functions = _scan(path.read_text(encoding="utf-8"), name)
                problems += found
                seen |= {(name, function) for function in functions}
    assert not problems, ("these read JSON without amateur_drawings.util.fileio.read_json_file / read_bounded_text "
                          "(no size limit, a traceback for a damaged file):\n" + "\n".join(problems))
    assert not [key for key in IN_MEMORY if key not in seen], "IN_MEMORY names json.loads calls no longer there"


def test_the_scan_tells_bounded_reads_from_raw_ones():
    source = '''
def raw_handle(path):
    with open(path) as handle:
        return json.load(handle)

def raw_text(path):
    return json.loads(path.read_text())

def raw_lines(path):
    return [json.loads(line) for line in open(path)]

def bounded(path):
    return [json.loads(line) for line in read_bounded_text(path, "log").splitlines()]

def bounded_file(path):
    return read_json_file(path, "record")
'''
    assert [problem.split(" ")[1] for problem in _scan(source, "x.py")[0]] == ["raw_handle:", "raw_text:", "raw_lines:"]


def test_a_damaged_or_huge_state_file_is_one_line_naming_it(tmp_path):
    """State files a user can hand a command (a curation stage's record, its embedding manifest, a generator's run
    record) are read through the bounded reader: damaged or above ``MAX_JSON_FILE_BYTES``, one line naming the
    file (they were a JSONDecodeError traceback, or read whole however large)."""
    import os

    import pytest

    from amateur_drawings.errors import ConfigError
    from amateur_drawings.safety.limits import MAX_JSON_FILE_BYTES
    from amateur_drawings.synth import SynthConfig
    from amateur_drawings.synth.generate import _check_run_config
    from filtering.config import read_stage_record
    from filtering.extract import load_embeddings

    record = tmp_path / "signals.json"
    record.write_text('{"signals_id": ')
    with pytest.raises(ConfigError, match=r"signals\.json: cannot read stage record: Expecting value"):
        read_stage_record(record, "no signals")
    os.truncate(record, MAX_JSON_FILE_BYTES + 1)
    with pytest.raises(ConfigError, match=rf"signals\.json: stage record of {MAX_JSON_FILE_BYTES + 1:,} bytes is "
                                          rf"above the limit of {MAX_JSON_FILE_BYTES:,} bytes$"):
        read_stage_record(record, "no signals")
    (tmp_path / "manifest.json").write_bytes(b"\xff\xfe{}")
    with pytest.raises(ConfigError, match=r"manifest\.json: cannot read embedding manifest: not UTF-8"):
        load_embeddings(tmp_path)
    (tmp_path / "synth_config.json").write_text("[1, 2")
    with pytest.raises(ConfigError, match=r"synth_config\.json: cannot read generator run record: .*; remove it "
                                          r"or use a fresh output folder$") as refused:
        _check_run_config(tmp_path, 0, SynthConfig(), "hash")
    assert "\n" not in str(refused.value)
