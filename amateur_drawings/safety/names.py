"""File names (and any other data) written into logs, error lines and text reports: one line each, always.

A file name may hold any character but ``/`` and NUL: an upload named ``bad\\nERROR forged.png`` would otherwise
write a second, forged log line, and one holding ``\\x1b[2J`` would clear the terminal of whoever reads the log.
:func:`printable` writes control characters (and Unicode's line and paragraph separators) as Python escapes; every
log record goes through :class:`OneLineFormatter` (``amateur-drawings`` installs it), so a record is one line
whatever its arguments hold.
"""

from __future__ import annotations

import logging
import re

_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029]")


def printable(text: object) -> str:
    """``str(text)`` with every control character written as its escape (``\\n``, ``\\x1b``)."""
    text = str(text)
    if not _CONTROL.search(text):
        return text
    return _CONTROL.sub(lambda match: match.group().encode("unicode_escape").decode("ascii"), text)


def printable_lines(text: str) -> str:
    """Like :func:`printable` but keeping the newlines of a message meant to be several lines (a list of problems):
    carriage returns, escape sequences and the other control characters are still escaped."""
    return "\n".join(printable(line) for line in str(text).split("\n"))


class OneLineFormatter(logging.Formatter):
    """A formatter whose records are one line each: the message (with its arguments) goes through
    :func:`printable`; a traceback, when one is logged, follows as it is."""

    def formatMessage(self, record: logging.LogRecord) -> str:  # noqa: N802 (logging's name)
        record.message = printable(record.message)
        return super().formatMessage(record)
