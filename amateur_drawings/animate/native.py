"""Whether the animation's C inner loops (``_native``, built at install time where a C compiler is found) are used.

``_native.render_mesh`` draws a frame and ``_native.gif_frame`` LZW-encodes one for a GIF, each the same arithmetic
as the numpy + OpenCV renderer and the ffmpeg GIF path they replace (``test_animate_native.py`` compares them), and
both release the GIL. Without the extension, or with ``AMATEUR_DRAWINGS_NATIVE=0`` in the environment (to time or
test the fallback), :data:`native` is None and the package uses those fallbacks.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from types import ModuleType

logger = logging.getLogger(__name__)


def _load() -> ModuleType | None:
    if os.environ.get("AMATEUR_DRAWINGS_NATIVE", "1").strip().lower() in ("0", "false", "no", "off"):
        return None
    try:
        from amateur_drawings.animate import _native
    except ImportError as error:  # not built: no compiler when the package was installed
        logger.debug("animation C loops not built (%s): numpy renderer and ffmpeg GIF encoder", error)
        return None
    # In a checkout, a failed rebuild (the extension is optional, so pip goes on) leaves the last one in place.
    source = Path(__file__).with_name("_native.c")
    if source.exists() and source.stat().st_mtime > Path(_native.__file__).stat().st_mtime:
        logger.warning("%s is older than %s: the C loops in use are stale; rebuild with `pip install -e .` "
                       "(or `python setup.py build_ext --inplace`, which shows the compiler's errors)",
                       _native.__file__, source)
    return _native


#: The ``_native`` extension module, or None where it is not built or switched off.
native: ModuleType | None = _load()
