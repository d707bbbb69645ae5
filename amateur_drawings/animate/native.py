"""Whether the animation's C inner loops (``_native``, built at install time where a C compiler is found) are used.

``_native.render_mesh`` draws a frame and ``_native.gif_frame`` LZW-encodes one for a GIF, each the same arithmetic
as the numpy + OpenCV renderer and the ffmpeg GIF path they replace (``test_animate_native.py`` compares them), and
both release the GIL. Without the extension, or with ``AMATEUR_DRAWINGS_NATIVE=0`` in the environment (to time or
test the fallback), :data:`native` is None and the package uses those fallbacks.
"""

from __future__ import annotations

import logging
import os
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
    return _native


#: The ``_native`` extension module, or None where it is not built or switched off.
native: ModuleType | None = _load()
