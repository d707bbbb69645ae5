"""Running a planted input in a subprocess with a memory limit and a timeout, and checking its error line."""

from __future__ import annotations

from pathlib import Path


REPO = Path(__file__).resolve().parents[2]
#: The address space a planted input may use in a subprocess: well above what the toolkit needs for the few
#: hundred bytes these tests plant, far below what an unchecked size would ask for.
MEMORY_LIMIT_BYTES = 3 * 2 ** 30
#: Commands that import torch map its shared libraries (about 5 GiB of address space) first.
TORCH_MEMORY_LIMIT_BYTES = 8 * 2 ** 30


def run_isolated(args: list[str], cwd: Path, timeout_s: float = 120, memory_bytes: int = MEMORY_LIMIT_BYTES,
                 stdin: str | None = None):
    """Run ``python ARGS`` in a subprocess with this tree on the path, its address space limited
    (``RLIMIT_AS``) and a timeout: a planted input that would crash, hang or blow up the toolkit fails the test
    instead of the test run. Returns the ``CompletedProcess`` (``returncode`` -11 for a segfault; a timeout
    raises ``subprocess.TimeoutExpired``)."""
    import os
    import resource
    import subprocess
    import sys

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))

    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
           "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout_s, preexec_fn=limit, input=stdin)


def run_cli(args: list[str], cwd: Path, **options):
    """``amateur-drawings ARGS`` in an isolated subprocess (see :func:`run_isolated`)."""
    return run_isolated(["-m", "amateur_drawings.cli.main", *args], cwd, **options)


def assert_one_line_error(result, *fragments: str) -> str:
    """The command failed with exit status 1 and one ``error: ...`` message on stderr (its first line, plus the
    problem lines of a multi-problem error) holding every fragment: no traceback, no crash."""
    assert result.returncode == 1, f"exit status {result.returncode}\n{result.stderr[-3000:]}"
    assert "Traceback" not in result.stderr, result.stderr[-3000:]
    lines = result.stderr.splitlines()
    starts = [n for n, line in enumerate(lines) if line.startswith("error: ")]
    assert len(starts) == 1, result.stderr[-3000:]
    message = "\n".join(lines[starts[0]:])
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    return message
