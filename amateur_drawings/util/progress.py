"""Progress of long jobs, one helper for all of them: a tqdm bar on a terminal, a plain line every few seconds when
stderr is a log file (so a 300-image ``synth`` log holds a handful of lines, not thousands of bar redraws), nothing
at all when quiet (``amateur-drawings -q``).

    with progress_bar(total=len(items), desc="eval success", unit="img") as bar:
        for item in items:
            ...
            bar.update(1)

    for item in progress_bar(items, desc="export"):   # wrapping an iterable works too

The mode is process-wide (:func:`set_progress_mode`) and travels to spawned worker processes through the
``AMATEUR_DRAWINGS_PROGRESS`` environment variable. A job's own ``disable=True`` (for example a ``--no-progress``
flag) always wins."""

from __future__ import annotations

import os
import sys
import time
from typing import Any, Iterable, Iterator, TextIO

MODES = ("auto", "bar", "log", "quiet")
ENV_VAR = "AMATEUR_DRAWINGS_PROGRESS"
#: Seconds between two lines in ``log`` mode.
LOG_INTERVAL_S = 5.0


def set_progress_mode(mode: str) -> None:
    """``auto`` (a bar on a terminal, lines in a log), ``bar``, ``log`` or ``quiet``; inherited by child processes."""
    if mode not in MODES:
        raise ValueError(f"progress mode {mode!r}: expected one of {', '.join(MODES)}")
    os.environ[ENV_VAR] = mode


def progress_mode(stream: TextIO | None = None) -> str:
    """The mode in effect for ``stream`` (stderr by default): ``bar``, ``log`` or ``quiet``."""
    mode = os.environ.get(ENV_VAR, "auto")
    if mode not in MODES:
        mode = "auto"
    if mode == "auto":
        stream = sys.stderr if stream is None else stream
        isatty = getattr(stream, "isatty", None)
        mode = "bar" if callable(isatty) and isatty() else "log"
    return mode


def progress_bar(iterable: Iterable | None = None, *, total: int | None = None, desc: str = "", unit: str = "it",
                 initial: int = 0, disable: bool = False, file: TextIO | None = None, **tqdm_options: Any):
    """A progress object with tqdm's core interface (``update``, ``set_postfix``, ``close``, iteration, context
    manager), chosen by the process-wide mode. Extra keyword arguments go to tqdm in ``bar`` mode only."""
    mode = "quiet" if disable else progress_mode(file)
    if mode == "bar":
        from tqdm import tqdm

        return tqdm(iterable, total=total, desc=desc, unit=unit, initial=initial, file=file, **tqdm_options)
    if total is None and iterable is not None and hasattr(iterable, "__len__"):
        total = len(iterable)  # type: ignore[arg-type]
    return LogProgress(iterable, total=total, desc=desc, unit=unit, initial=initial, file=file,
                       silent=mode == "quiet")


class LogProgress:
    """Progress as a line every :data:`LOG_INTERVAL_S` seconds (and one at the end), or silent."""

    def __init__(self, iterable: Iterable | None = None, *, total: int | None = None, desc: str = "",
                 unit: str = "it", initial: int = 0, file: TextIO | None = None, silent: bool = False,
                 interval_s: float | None = None) -> None:
        self.iterable, self.total, self.desc, self.unit = iterable, total, desc, unit
        self.n = self._start = initial
        self.file, self.silent = file, silent
        self.interval_s = LOG_INTERVAL_S if interval_s is None else interval_s
        self._postfix = ""
        self._started = self._last = time.monotonic()
        self._closed = False

    def __iter__(self) -> Iterator:
        for item in self.iterable or ():
            yield item
            self.update(1)
        self.close()

    def __enter__(self) -> "LogProgress":
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __len__(self) -> int:
        return self.total or 0

    def update(self, n: int = 1) -> None:
        self.n += n
        now = time.monotonic()
        if now - self._last >= self.interval_s:
            self._last = now
            self._write()

    def set_postfix(self, ordered_dict: dict | None = None, refresh: bool = True, **values: Any) -> None:
        values = {**(ordered_dict or {}), **values}
        self._postfix = ", ".join(f"{key}={value}" for key, value in values.items())

    def set_postfix_str(self, text: str = "", refresh: bool = True) -> None:
        self._postfix = text

    def set_description(self, desc: str = "", refresh: bool = True) -> None:
        self.desc = desc

    def refresh(self) -> None:
        pass

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            if self.n > self._start or self.total:
                self._write(final=True)

    def line(self, final: bool = False) -> str:
        elapsed = time.monotonic() - self._started
        done = self.n - self._start
        rate = done / elapsed if elapsed > 0 else 0.0
        count = f"{self.n}/{self.total}" if self.total else f"{self.n}"
        parts = [f"{self.desc}: {count} {self.unit}"]
        if self.total:
            parts[0] += f" ({100.0 * self.n / self.total:.0f}%)"
        parts.append(f"{elapsed:.0f} s")
        if rate > 0:
            parts.append(f"{rate:.3g} {self.unit}/s")
            if self.total and not final and self.n < self.total:
                parts.append(f"ETA {(self.total - self.n) / rate:.0f} s")
        if final:
            parts.append("done")
        text = ", ".join(parts)
        return f"{text} [{self._postfix}]" if self._postfix else text

    def _write(self, final: bool = False) -> None:
        if not self.silent:
            stream = sys.stderr if self.file is None else self.file
            print(self.line(final), file=stream, flush=True)
