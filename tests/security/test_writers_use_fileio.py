"""No command writes over its own input, and a writer cannot slip past the check: every call in the toolkit's code
that writes, replaces, renames or copies a file (``open`` for writing, ``np.save``, ``torch.save``, ``cv2.imwrite``,
``onnx.save``, ``shutil.copy*``, ``os.replace``, ``Path.write_text``, ...) is one of ``amateur_drawings/util/fileio.py``'s
helpers, or writes the temporary file of an ``atomic_path`` block it stands in (whose target the guard checked),
or an in-memory buffer, or stands in :data:`ALLOWED` with the reason it cannot reach an input. The behaviour itself
(a command given its input as its output refuses in one line) is tested in test_lost_data.py."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
#: The code the CLI runs (bench/, docs/ and tests/ write their own scratch files).
FOLDERS = ("amateur_drawings", "training", "eval", "filtering")
FILEIO = "amateur_drawings/util/fileio.py"
WRITE_MODE = set("wax+")
#: Calls that write (or replace) the file their argument at the given position names.
WRITERS = {"open": 0, "io.open": 0, "os.fdopen": 0, "np.save": 0, "np.savez": 0, "np.savez_compressed": 0,
           "np.savetxt": 0, "np.lib.format.open_memmap": 0, "np.memmap": 0, "torch.save": 1, "onnx.save": 1,
           "onnx.save_model": 1, "torch.onnx.export": 2, "quantize_static": 1, "cv2.imwrite": 0,
           "imageio_ffmpeg.write_frames": 0, "shutil.copy": 1, "shutil.copy2": 1, "shutil.copyfile": 1,
           "shutil.copytree": 1, "shutil.move": 1, "os.replace": 1, "os.rename": 1, "os.symlink": 1, "os.link": 1,
           "tarfile.open": 0, "zipfile.ZipFile": 0}
#: Methods that write: ``Path.write_text``, ``Image.save``, ... (any receiver: a method of ours of the same name is
#: listed in ALLOWED); ``rename`` and ``replace`` with one argument (``str.replace`` takes two).
WRITING_METHODS = {"write_text", "write_bytes", "tofile", "symlink_to", "hardlink_to", "save", "savefig"}
#: (file, function, call) -> why the write cannot replace an input of the command.
ALLOWED = {
    ("amateur_drawings/animate/output/gif.py", "gif_consumer.consume", "open"):
        "writes the temporary file FrameSink's atomic_path made (FrameSink hands it to start(tmp))",
    ("amateur_drawings/animate/output/ffmpeg.py", "start_writer", "imageio_ffmpeg.write_frames"):
        "ffmpeg writes the temporary file FrameSink's atomic_path made (FrameSink hands it to start(tmp))",
    ("amateur_drawings/annotate/server.py", "_Handler._handle", ".save"):
        "the editor's save (AnnotationSource.save), which writes through atomic_path in annotate/sources.py",
    ("amateur_drawings/annotate/sources.py", "CharacterSource._backup", "shutil.copy2"):
        "copies the folder's files into the backup folder it has just made (removed first), once",
    ("amateur_drawings/annotate/sources.py", "CharacterSource._backup", "os.replace"):
        "renames that new backup folder into place, only when there is none",
    ("amateur_drawings/review/decisions.py", "_locked", "open"):
        "opens the lock file beside the decision log for flock in append mode: it writes nothing",
}


def _dotted(node: ast.AST) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        inner = _dotted(node.value)
        return f"{inner}.{node.attr}" if inner else None
    return None


def _argument(call: ast.Call, position: int, keyword: str) -> ast.AST | None:
    for item in call.keywords:
        if item.arg == keyword:
            return item.value
    return call.args[position] if len(call.args) > position else None


def _writes(call: ast.Call) -> tuple[str, ast.AST | None] | None:
    """(the writing call's name, its target) when ``call`` writes a file."""
    name = _dotted(call.func)
    method = call.func.attr if isinstance(call.func, ast.Attribute) else None
    if name in ("open", "io.open", "os.fdopen"):
        mode = _argument(call, 1, "mode")
        if mode is None or (isinstance(mode, ast.Constant) and isinstance(mode.value, str)
                            and not set(mode.value) & WRITE_MODE):
            return None  # read only
        return name, call.args[0] if call.args else None
    if method == "open" and name not in WRITERS:  # Path.open("w"); not Image.open(path), webbrowser.open(url)
        mode = _argument(call, 0, "mode")
        if isinstance(mode, ast.Constant) and isinstance(mode.value, str) and set(mode.value) & WRITE_MODE:
            return ".open", None
        return None
    if name in WRITERS:
        if name in ("np.lib.format.open_memmap", "np.memmap"):
            mode = _argument(call, 1, "mode")
            if isinstance(mode, ast.Constant) and mode.value in ("r", "c"):
                return None
        return name, _argument(call, WRITERS[name], "f")
    if method in WRITING_METHODS:
        return f".{method}", call.args[0] if method == "save" and call.args else None
    if method in ("replace", "rename") and len(call.args) == 1 and not call.keywords:
        return f".{method}", call.args[0]
    return None


class _Writers(ast.NodeVisitor):
    """The writing calls of one module outside ``with atomic_path(...)`` blocks, whose target is no in-memory
    buffer (a name bound to ``io.BytesIO()``), as (function, call, line)."""

    def __init__(self):
        self.scope: list[str] = []
        self.atomic = 0
        self.buffers: set[str] = set()
        self.found: list[tuple[str, str, int]] = []

    def _scoped(self, node, name):
        self.scope.append(name)
        self.generic_visit(node)
        self.scope.pop()

    def visit_ClassDef(self, node):
        self._scoped(node, node.name)

    def visit_FunctionDef(self, node):
        self._scoped(node, node.name)

    visit_AsyncFunctionDef = visit_FunctionDef

    def visit_Assign(self, node):
        if isinstance(node.value, ast.Call) and _dotted(node.value.func) in ("io.BytesIO", "BytesIO", "io.StringIO"):
            self.buffers.update(target.id for target in node.targets if isinstance(target, ast.Name))
        self.generic_visit(node)

    def visit_With(self, node):
        entered = 0
        for item in node.items:  # ``with atomic_path(p) as tmp, open(tmp, "wb")``: the open is inside
            self.atomic += entered
            self.visit(item)
            self.atomic -= entered
            if isinstance(item.context_expr, ast.Call) and (_dotted(item.context_expr.func) or "").endswith("atomic_path"):
                entered += 1
        self.atomic += entered
        for statement in node.body:
            self.visit(statement)
        self.atomic -= entered

    def visit_Call(self, node):
        found = _writes(node)
        if found and not self.atomic and not (isinstance(found[1], ast.Name) and found[1].id in self.buffers):
            self.found.append((".".join(self.scope) or "<module>", found[0], node.lineno))
        self.generic_visit(node)


def writers_outside_fileio() -> dict[tuple[str, str, str], list[int]]:
    found: dict[tuple[str, str, str], list[int]] = {}
    for folder in FOLDERS:
        for path in sorted((REPO / folder).rglob("*.py")):
            name = str(path.relative_to(REPO))
            if name == FILEIO:
                continue
            visitor = _Writers()
            visitor.visit(ast.parse(path.read_text(encoding="utf-8"), name))
            for function, call, line in visitor.found:
                found.setdefault((name, function, call), []).append(line)
    return found


def test_every_file_write_goes_through_the_fileio_helpers():
    found = writers_outside_fileio()
    bypassing = [f"{name}:{lines[0]} {function}: {call}" for (name, function, call), lines in sorted(found.items())
                 if (name, function, call) not in ALLOWED]
    assert not bypassing, ("these write files without amateur_drawings/util/fileio.py (atomic_write_*, atomic_path, "
                           "append_text, copy_file, replace_file), so the check that no command writes over its "
                           "input does not see them:\n" + "\n".join(bypassing))
    stale = [key for key in ALLOWED if key not in found]
    assert not stale, f"ALLOWED names writes that are no longer there: {stale}"


def test_the_scan_sees_each_kind_of_write():
    """The scan itself: raw writes are found, the same writes in an atomic_path block or into a buffer are not."""
    source = '''
def raw(path, data, model, image):
    open(path, "w").write(data)
    np.save(path, data)
    torch.save(model, path)
    cv2.imwrite(str(path), image)
    Path(path).write_bytes(data)
    Image.fromarray(image).save(path)
    shutil.copyfile(path, path + ".bak")
    os.replace(path, path + ".old")
    Path(path).rename(path + ".old")
    Path(path).open("a")

def fine(path, data, model, image):
    open(path).read()
    Path(path).open().read()
    Image.open(path)
    text = data.replace("a", "b")
    buffer = io.BytesIO()
    torch.save(model, buffer)
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        handle.write(data)
    with atomic_path(path) as tmp:
        np.save(tmp, data)
'''
    visitor = _Writers()
    visitor.visit(ast.parse(source))
    assert [call for function, call, _ in visitor.found if function == "raw"] == [
        "open", "np.save", "torch.save", "cv2.imwrite", ".write_bytes", ".save", "shutil.copyfile", "os.replace",
        ".rename", ".open"]
    assert [call for function, call, _ in visitor.found if function == "fine"] == []


def test_the_helpers_the_writers_now_use_refuse_an_input(tmp_path):
    """append_text (the training log), copy_file (the report's loss curves) and replace_file (a decision log moved
    aside) refuse to replace an input of the running command, in one line naming it; outside a command they write."""
    import pytest

    from amateur_drawings.errors import OutputError
    from amateur_drawings.util.fileio import append_text, copy_file, guard_inputs, replace_file
    from training.sweep_layout import RunLayout
    from training.train_log import TrainLog

    given = tmp_path / "given.txt"
    given.write_text("keep\n")
    other = tmp_path / "other.txt"
    other.write_text("other\n")
    with guard_inputs([given], [("--out", tmp_path)]):
        for write in (lambda: append_text(given, "x"), lambda: copy_file(other, given),
                      lambda: replace_file(other, given), lambda: replace_file(given, tmp_path / "moved.txt")):
            with pytest.raises(OutputError, match=r"given\.txt.*never writes over its input") as refused:
                write()
            assert "\n" not in str(refused.value)
        log = TrainLog(RunLayout(tmp_path))
        log.files.train_log_jsonl.symlink_to(given)  # the training log, a link to the input
        with pytest.raises(OutputError, match=r"train_log\.jsonl, which is the input .*given\.txt"):
            log.iteration(1, 0, 0.1, {"loss": 1.0})
    assert given.read_text() == "keep\n" and other.exists()
    append_text(tmp_path / "log.txt", "a\n", sync=False)
    assert copy_file(tmp_path / "log.txt", tmp_path / "copy.txt").read_text() == "a\n"
    assert replace_file(tmp_path / "copy.txt", tmp_path / "moved.txt").read_text() == "a\n"
