"""Whether this machine can build the package's C extension: a C compiler and Python's headers."""

from __future__ import annotations

import shutil
import sysconfig
from pathlib import Path


def c_compiler() -> str | None:
    """The C compiler setuptools would use here (``gcc`` or ``cc``), or None."""
    return shutil.which("gcc") or shutil.which("cc")


def can_build_extensions() -> bool:
    """A C compiler and ``Python.h``: what ``pip install`` needs to build ``amateur_drawings.animate._native``."""
    return c_compiler() is not None and (Path(sysconfig.get_paths()["include"]) / "Python.h").exists()
