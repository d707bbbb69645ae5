"""Whether the animation's C inner loops (``_native``, built at install time where a C compiler is found) are used.

``_native.render_mesh`` draws a frame and ``_native.gif_frame`` LZW-encodes one for a GIF, each the same arithmetic
as the numpy + OpenCV renderer and the ffmpeg GIF path they replace (``test_animate_native.py`` compares them), and
both release the GIL; ``_solve`` (:data:`solve`) is ARAP's linear algebra (:mod:`.arap`), so the job does not
import SciPy. Without the extensions, or with ``AMATEUR_DRAWINGS_NATIVE=0`` in the environment (to time or
test the fallback), :data:`native` and :data:`solve` are None and the package uses those fallbacks (SciPy for
ARAP).
"""

from __future__ import annotations

import importlib
import logging
import os
from pathlib import Path
from types import ModuleType

logger = logging.getLogger(__name__)


def _load(name: str, fallback: str) -> ModuleType | None:
    if os.environ.get("AMATEUR_DRAWINGS_NATIVE", "1").strip().lower() in ("0", "false", "no", "off"):
        return None
    try:
        module = importlib.import_module(f"amateur_drawings.animate.{name}")
    except ImportError as error:  # not built: no compiler when the package was installed
        logger.debug("animation C extension %s not built (%s): %s", name, error, fallback)
        return None
    # In a checkout, a failed rebuild (the extension is optional, so pip goes on) leaves the last one in place.
    source = Path(__file__).with_name(f"{name}.c")
    if source.exists() and source.stat().st_mtime > Path(module.__file__).stat().st_mtime:
        logger.warning("%s is older than %s: the C loops in use are stale; rebuild with `pip install -e .` "
                       "(or `python setup.py build_ext --inplace`, which shows the compiler's errors)",
                       module.__file__, source)
    return module


#: The ``_native`` extension module, or None where it is not built or switched off.
native: ModuleType | None = _load("_native", "numpy renderer and ffmpeg GIF encoder")
#: The ``_solve`` extension module (ARAP's envelope Cholesky and sparse products), or None: SciPy then.
solve: ModuleType | None = _load("_solve", "ARAP through SciPy")
