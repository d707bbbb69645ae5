"""The one progress helper: a bar on a terminal, a line every few seconds in a log, nothing when quiet."""

import io
import subprocess
import sys

import pytest

from amateur_drawings.util import progress as progress_module
from amateur_drawings.util.progress import LogProgress, progress_bar, progress_mode, set_progress_mode


class FakeTerminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture(autouse=True)
def auto_mode(monkeypatch):
    monkeypatch.setenv(progress_module.ENV_VAR, "auto")


def test_a_log_file_gets_a_line_every_interval_not_every_update(monkeypatch):
    clock = [0.0]
    monkeypatch.setattr(progress_module.time, "monotonic", lambda: clock[0])
    log = io.StringIO()
    with progress_bar(total=300, desc="synth", unit="img", file=log) as bar:
        assert isinstance(bar, LogProgress)
        for _ in range(300):
            clock[0] += 1.0  # one second per image: a line every 5 images
            bar.update(1)
    lines = log.getvalue().splitlines()
    assert len(lines) == 61  # 60 interval lines and the final one, not 300
    assert lines[-1].startswith("synth: 300/300 img (100%)") and lines[-1].endswith("done")
    assert "ETA" in lines[0]


def test_a_quick_job_in_a_log_writes_one_final_line():
    log = io.StringIO()
    for _ in progress_bar(range(7), desc="export", unit="model", file=log):
        pass
    assert log.getvalue().splitlines() == [line for line in log.getvalue().splitlines() if "7/7 model" in line]
    assert len(log.getvalue().splitlines()) == 1


def test_a_terminal_gets_a_tqdm_bar():
    terminal = FakeTerminal()
    assert progress_mode(terminal) == "bar"
    with progress_bar(total=3, desc="train", file=terminal) as bar:
        assert type(bar).__module__.startswith("tqdm")
        bar.update(3)
    assert "3/3" in terminal.getvalue()


def test_quiet_and_disable_write_nothing():
    log = io.StringIO()
    set_progress_mode("quiet")
    with progress_bar(total=3, desc="quiet", file=log) as bar:
        bar.update(3)
    set_progress_mode("auto")
    with progress_bar(total=3, desc="disabled", file=log, disable=True) as bar:
        bar.update(3)
    assert log.getvalue() == ""


def test_unknown_mode_is_refused():
    with pytest.raises(ValueError, match="progress mode 'loud'"):
        set_progress_mode("loud")


def _synth(tmp_path, *flags):
    return subprocess.run([sys.executable, "-m", "amateur_drawings.cli.main", *flags, "synth", str(tmp_path / "s"),
                           "--num", "2", "--no-noise"], capture_output=True, text=True, check=True)


def test_cli_quiet_flag_silences_progress_and_log_level_is_taken(tmp_path):
    loud = _synth(tmp_path)
    assert "synth: 2/2 img (100%)" in loud.stderr  # stderr is a pipe here: plain lines, no bar redraws
    quiet = _synth(tmp_path / "q", "-q")
    assert quiet.stderr == ""
    informed = _synth(tmp_path, "-q", "--log-level", "info")  # the first run's folder: it says what it reuses
    assert "INFO" in informed.stderr and "already complete" in informed.stderr and "synth:" not in informed.stderr


def test_every_job_reports_progress_through_the_one_helper():
    from pathlib import Path

    repo = Path(__file__).resolve().parents[3]
    direct = [str(path.relative_to(repo)) for folder in ("amateur_drawings", "training", "eval", "filtering")
              for path in (repo / folder).rglob("*.py")
              if path.name != "progress.py" and ("import tqdm" in path.read_text() or "from tqdm" in path.read_text())]
    assert not direct
