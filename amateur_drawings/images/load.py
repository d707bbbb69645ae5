"""The one image loader of the project: a file's bytes to an oriented ``uint8`` array, or an ``ImageLoadError``.

Everything that reads a photo goes through :func:`load_image` (pixels) or :func:`read_image_size` (header only).
Both work in the *oriented* frame, the one the COCO annotations live in: the EXIF Orientation tag is applied.
The format comes from the bytes, never the file name (the reference sample photos are JPEGs named ``.png``).

Conversions to the requested mode:

- alpha (RGBA, LA, PA, palette with transparency) is composited on white for ``"RGB"`` and ``"L"``: a transparent
  background on a drawing app's export is paper, not black;
- 16-bit greyscale (``I;16*``, and ``I``, read as 16-bit) is scaled to 8 bits with rounding (65535 -> 255), not clipped;
- CMYK (Adobe-inverted JPEGs included, PIL reads the APP14 marker), 1-bit, greyscale and palette go through PIL;
- animated files give their first frame.
"""

from __future__ import annotations

import logging
import os
import posixpath
import warnings
from pathlib import Path
from typing import Literal

import numpy as np
from PIL import ExifTags, Image, ImageFile, UnidentifiedImageError

from amateur_drawings.errors import ImageLoadError
from amateur_drawings.util.fileio import note_input

logger = logging.getLogger(__name__)

#: 100 megapixels. Phone photos are 12-50 MP (a 48 MP sensor gives 8064x6048); one decoded RGB image at the limit
#: is 300 MB. The 200 MP mode of some phones exceeds it: pass a larger ``max_pixels`` for those. PIL's own guard
#: (``PIL.Image.MAX_IMAGE_PIXELS``, an error above twice its ~89.5 MP) still applies on top of this one.
DEFAULT_MAX_PIXELS = 100_000_000

#: Formats tried when identifying a file's bytes. Header-less readers (TGA and the like) are left out because they
#: accept random bytes as an image.
SUPPORTED_FORMATS = ("JPEG", "PNG", "WEBP", "GIF", "BMP", "TIFF")

ImageMode = Literal["RGB", "RGBA", "L"]
_MODES = ("RGB", "RGBA", "L")

# EXIF Orientation value -> the transpose that brings the stored pixels upright (EXIF 2.32, tag 0x0112).
_TRANSPOSE = {
    2: Image.Transpose.FLIP_LEFT_RIGHT,
    3: Image.Transpose.ROTATE_180,
    4: Image.Transpose.FLIP_TOP_BOTTOM,
    5: Image.Transpose.TRANSPOSE,
    6: Image.Transpose.ROTATE_270,
    7: Image.Transpose.TRANSVERSE,
    8: Image.Transpose.ROTATE_90,
}
_SWAPS_AXES = frozenset({5, 6, 7, 8})


#: Set to 1 to allow ``file_name`` values outside the images folder (absolute paths, ``..``) for a dataset that
#: really uses them. Off by default: an annotation file is data, and must not make the toolkit read other files.
OUTSIDE_PATHS_ENV = "AMATEUR_DRAWINGS_ALLOW_OUTSIDE_IMAGE_PATHS"


def outside_paths_allowed() -> bool:
    """Whether the user opted in (``AMATEUR_DRAWINGS_ALLOW_OUTSIDE_IMAGE_PATHS=1``) to image paths outside the
    images folder."""
    return os.environ.get(OUTSIDE_PATHS_ENV, "").strip().lower() in ("1", "true", "yes")


def file_name_problem(file_name: str) -> str | None:
    """Why ``file_name`` would point outside its images folder, or None when it stays inside.

    Absolute paths (``/etc/passwd``, ``C:\\x``, ``\\\\server\\x``) and names that climb out with ``..`` are refused
    whatever the folder; both separators count, so a Windows-made file is judged the same on every machine.
    """
    if "\x00" in file_name:
        return "contains a NUL byte"
    normal = file_name.replace("\\", "/")
    if normal.startswith("/") or (len(normal) > 1 and normal[1] == ":" and normal[0].isalpha()):
        return "is an absolute path"
    normalized = posixpath.normpath(normal)
    if normalized == ".." or normalized.startswith("../"):
        return "climbs out of the images folder with '..'"
    return None


def image_path(images_dir: str | os.PathLike, file_name: str, allow_outside: bool | None = None) -> Path:
    """``images_dir / file_name``, refused with an :class:`ImageLoadError` when ``file_name`` points outside
    ``images_dir`` (see :func:`file_name_problem`) unless ``allow_outside`` (default: :func:`outside_paths_allowed`).
    Nothing is opened for a refused name."""
    if allow_outside is None:
        allow_outside = outside_paths_allowed()
    problem = None if allow_outside else file_name_problem(str(file_name))
    path = Path(images_dir) / file_name
    if problem is None and not allow_outside:
        problem = link_problem(images_dir, path)
    if problem is not None:
        raise ImageLoadError(f"file_name {str(file_name)!r} {problem}: image paths must stay inside the images "
                             f"folder {images_dir} (set {OUTSIDE_PATHS_ENV}=1 for a dataset that needs them)")
    return path


def link_problem(folder: str | os.PathLike, path: str | os.PathLike) -> str | None:
    """Why ``path``, inside ``folder`` by its name, is not inside it once symbolic links are followed (a link
    leaving the folder, a link loop), or None. A path that does not exist has no problem here (its reader says it
    is missing)."""
    try:
        real = os.path.realpath(path, strict=True)
    except FileNotFoundError:
        return None
    except OSError as error:  # ELOOP: a link loop
        return f"cannot be followed ({error.strerror or error})"
    root = os.path.realpath(folder)
    if os.path.commonpath([real, root]) != root:
        named = os.path.abspath(folder)
        by_name = os.path.commonpath([os.path.abspath(path), named]) == named
        return "is a symbolic link that leaves the images folder" if by_name else "leaves the images folder"
    return None


def list_image_files(folder: str | os.PathLike, suffixes: tuple[str, ...]) -> tuple[list[Path], list[str]]:
    """Every file under ``folder`` whose suffix is one of ``suffixes`` (sorted), and the problems of the entries
    left out, one line each (file names escaped): links that leave the folder or loop are refused, links to folders
    are not followed. The one rule for image folders, as :func:`image_path` applies it to recorded names."""
    folder = Path(folder)
    files: list[Path] = []
    refused: list[str] = []
    for root, dirs, names in os.walk(folder, followlinks=False):
        for name in sorted(dirs):
            if os.path.islink(os.path.join(root, name)):
                refused.append(f"{os.path.relpath(os.path.join(root, name), folder)!r}: a link to a folder "
                               "(not followed)")
        for name in names:
            path = Path(root) / name
            if path.suffix.lower() not in suffixes:
                continue
            problem = link_problem(folder, path) if path.is_symlink() else None
            if problem is not None:
                refused.append(f"{path.relative_to(folder).as_posix()!r} {problem}")
            elif path.is_file():
                files.append(path)
    return sorted(files), refused


def load_image(
    path: str | os.PathLike, *, mode: ImageMode = "RGB", max_pixels: int | None = DEFAULT_MAX_PIXELS
) -> np.ndarray:
    """Decode ``path`` into an oriented array: ``(H, W, 3)`` for RGB, ``(H, W, 4)`` for RGBA, ``(H, W)`` for L; uint8.

    Images with more than ``max_pixels`` pixels are refused from their header, before decoding (``None``: no limit
    of ours). Raises :class:`ImageLoadError` for missing, empty, unidentifiable, corrupt, truncated or too-large files.
    """
    if mode not in _MODES:
        raise ValueError(f"mode must be one of {_MODES}, got {mode!r}")
    if max_pixels is not None and max_pixels <= 0:
        raise ValueError(f"max_pixels must be positive or None, got {max_pixels!r}")
    if ImageFile.LOAD_TRUNCATED_IMAGES:
        # A programming error, not a bad file: with the flag set, PIL pads truncated files with grey and says nothing.
        raise RuntimeError(
            "PIL.ImageFile.LOAD_TRUNCATED_IMAGES was set to True in this process; load_image refuses to run because "
            "truncated images would load silently. Find the code that sets it and remove it."
        )
    path = Path(path)
    with _open(path) as image:
        width, height = image.size
        if max_pixels is not None and width * height > max_pixels:
            raise ImageLoadError(
                f"{path}: image is {width}x{height} = {width * height:,} pixels, above the limit of "
                f"{int(max_pixels):,} (max_pixels); refused before decoding"
            )
        if image.mode == "F":
            raise ImageLoadError(f"{path}: 32-bit floating-point ('F') pixels are not supported")
        orientation = _orientation(image, path)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", Image.DecompressionBombWarning)  # our limit replaces PIL's warning
                image.load()
        except MemoryError:
            raise
        except Exception as error:  # PIL raises OSError, SyntaxError, ValueError, struct.error, zlib.error...
            raise ImageLoadError(f"{path}: corrupt or truncated {image.format} data: {error}") from error
        try:
            converted = _convert(image, mode)
            if orientation in _TRANSPOSE:
                converted = converted.transpose(_TRANSPOSE[orientation])
            array = np.array(converted, dtype=np.uint8)
        except MemoryError:
            raise
        except Exception as error:
            message = f"{path}: cannot convert {image.format} mode {image.mode} to {mode}: {error}"
            raise ImageLoadError(message) from error
    note_input(path)
    return array


def read_image_size(path: str | os.PathLike) -> tuple[int, int]:
    """``(width, height)`` of ``path`` in the oriented frame, read from the header without decoding pixels.

    It cannot see truncation or corrupt pixel data (only :func:`load_image` can). Raises :class:`ImageLoadError`.
    """
    path = Path(path)
    with _open(path) as image:
        width, height = image.size
        if _orientation(image, path) in _SWAPS_AXES:
            return height, width
        return width, height


def _register_supported_formats() -> None:
    """Import the plugins of :data:`SUPPORTED_FORMATS` only: ``Image.open`` with a format it has not registered yet
    imports every one of Pillow's ~45 plugins (``Image.init``), which no caller here needs."""
    from PIL import BmpImagePlugin, GifImagePlugin, JpegImagePlugin, PngImagePlugin, TiffImagePlugin  # noqa: F401
    from PIL import WebPImagePlugin  # noqa: F401


def _open(path: Path) -> Image.Image:
    """Open ``path`` lazily (header only), turning every failure into an :class:`ImageLoadError`."""
    try:
        size_bytes = path.stat().st_size
    except FileNotFoundError as error:
        raise ImageLoadError(f"{path}: file not found") from error
    except OSError as error:
        raise ImageLoadError(f"{path}: cannot read file: {error}") from error
    if path.is_dir():
        raise ImageLoadError(f"{path}: is a directory, not an image file")
    if size_bytes == 0:
        raise ImageLoadError(f"{path}: empty file (0 bytes)")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            _register_supported_formats()
            return Image.open(path, formats=SUPPORTED_FORMATS)
    except Image.DecompressionBombError as error:
        raise ImageLoadError(f"{path}: image too large, refused by PIL before decoding: {error}") from error
    except UnidentifiedImageError as error:
        with open(path, "rb") as handle:
            head = handle.read(8)
        raise ImageLoadError(
            f"{path}: not a recognised image ({', '.join(SUPPORTED_FORMATS)}); first bytes {head!r}"
        ) from error
    except MemoryError:
        raise
    except Exception as error:
        raise ImageLoadError(f"{path}: cannot read image header: {error}") from error


def _orientation(image: Image.Image, path: Path) -> int:
    """The EXIF Orientation value (1 when absent or invalid), read from header metadata only."""
    try:
        # The base-class method on purpose: PNG's override decodes the pixels to look for a late eXIf chunk, and
        # load_image and read_image_size must agree on the frame.
        exif = Image.Image.getexif(image)
        orientation = int(exif.get(ExifTags.Base.Orientation, 1))
    except Exception as error:  # malformed EXIF block on otherwise fine pixels: keep the stored frame, say so
        logger.warning("%s: unreadable EXIF, orientation taken as 1 (%s)", path, error)
        return 1
    return orientation if orientation in range(1, 9) else 1


def _convert(image: Image.Image, mode: ImageMode) -> Image.Image:
    """Convert a loaded PIL image of any mode to ``mode``, compositing alpha on white unless ``mode`` is RGBA."""
    if image.mode.startswith("I"):
        image = _sixteen_bit_to_l(image)
    has_alpha = image.mode in ("RGBA", "LA", "PA", "RGBa", "La") or "transparency" in image.info
    if has_alpha:
        image = image.convert("RGBA")
        if mode != "RGBA":
            white = Image.new("RGBA", image.size, (255, 255, 255, 255))
            image = Image.alpha_composite(white, image)
    elif image.mode not in ("RGB", "L"):
        image = image.convert("RGB")  # CMYK, YCbCr, 1-bit, palette...: PIL's own conversions
    return image if image.mode == mode else image.convert(mode)


def _sixteen_bit_to_l(image: Image.Image) -> Image.Image:
    """Scale 16-bit greyscale (``I;16``, ``I;16B``, ``I``) to 8-bit ``L`` with rounding; ``I`` is read as 0..65535."""
    values = np.clip(np.asarray(image).astype(np.int64), 0, 65535)
    return Image.fromarray(((values * 255 + 32767) // 65535).astype(np.uint8))
