"""Tests for the image loader: every odd or broken input is generated here in ``tmp_path``."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageFile

from amateur_drawings.errors import ImageLoadError
from amateur_drawings.images.load import DEFAULT_MAX_PIXELS, load_image, read_image_size

HEIGHT, WIDTH = 48, 64


def load_unchanged(path: Path, **kwargs) -> np.ndarray:
    """``load_image`` that also asserts the source file's bytes are untouched."""
    before = path.read_bytes()
    array = load_image(path, **kwargs)
    assert path.read_bytes() == before
    return array


def quadrants() -> np.ndarray:
    """An upright (48, 64, 3) picture whose four 8x8-aligned blocks have distinct colours, so any flip shows."""
    upright = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
    upright[:24, :32] = (255, 0, 0)
    upright[:24, 32:] = (0, 255, 0)
    upright[24:, :32] = (0, 0, 255)
    upright[24:, 32:] = (255, 255, 0)
    return upright


# How a viewer turns stored pixels upright for each EXIF orientation, written with numpy independently of PIL.
DISPLAY = {
    1: lambda a: a,
    2: lambda a: a[:, ::-1],
    3: lambda a: a[::-1, ::-1],
    4: lambda a: a[::-1],
    5: lambda a: a.transpose(1, 0, 2),
    6: lambda a: np.rot90(a, -1),
    7: lambda a: a[::-1, ::-1].transpose(1, 0, 2),
    8: lambda a: np.rot90(a, 1),
}
# Stored pixels that display as the upright picture: every display transform is its own inverse but 6 and 8.
STORE = {**DISPLAY, 6: DISPLAY[8], 8: DISPLAY[6]}


def png_bytes(width: int, height: int, bit_depth: int, colour_type: int, rows: bytes, compress: bool = True) -> bytes:
    """A minimal PNG written by hand (PIL cannot write 16-bit RGB, nor a header that lies about its size)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", width, height, bit_depth, colour_type, 0, 0, 0)
    data = zlib.compress(rows) if compress else rows
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", data) + chunk(b"IEND", b"")


@pytest.mark.parametrize("orientation", range(1, 9))
def test_exif_orientation_is_applied(tmp_path, orientation):
    path = tmp_path / f"orientation_{orientation}.jpg"
    exif = Image.Exif()
    exif[0x0112] = orientation
    stored = np.ascontiguousarray(STORE[orientation](quadrants()))
    Image.fromarray(stored).save(path, "JPEG", quality=95, exif=exif.tobytes())

    loaded = load_unchanged(path)

    with Image.open(path) as raw:
        decoded_as_stored = np.array(raw.convert("RGB"))
    np.testing.assert_array_equal(loaded, DISPLAY[orientation](decoded_as_stored))
    assert loaded.shape == (HEIGHT, WIDTH, 3)
    assert np.abs(loaded.astype(int) - quadrants()).mean() < 4  # upright, whatever the stored frame
    assert read_image_size(path) == (WIDTH, HEIGHT)


def test_png_exif_orientation_agrees_with_size(tmp_path):
    path = tmp_path / "rotated.png"
    exif = Image.Exif()
    exif[0x0112] = 6
    Image.fromarray(np.ascontiguousarray(STORE[6](quadrants()))).save(path, exif=exif.tobytes())
    np.testing.assert_array_equal(load_unchanged(path), quadrants())  # lossless: exact
    assert read_image_size(path) == (WIDTH, HEIGHT)


def test_invalid_orientation_value_is_ignored(tmp_path):
    path = tmp_path / "orientation_9.jpg"
    exif = Image.Exif()
    exif[0x0112] = 9
    Image.fromarray(quadrants()).save(path, "JPEG", quality=95, exif=exif.tobytes())
    assert load_unchanged(path).shape == (HEIGHT, WIDTH, 3)
    assert read_image_size(path) == (WIDTH, HEIGHT)


def test_format_comes_from_bytes_not_extension(tmp_path):
    as_jpg = tmp_path / "photo.jpg"
    Image.fromarray(quadrants()).save(as_jpg, "JPEG", quality=95)
    as_png = tmp_path / "photo.png"
    as_png.write_bytes(as_jpg.read_bytes())
    np.testing.assert_array_equal(load_unchanged(as_png), load_unchanged(as_jpg))
    assert read_image_size(as_png) == (WIDTH, HEIGHT)


def test_output_modes_and_dtype(tmp_path):
    path = tmp_path / "rgb.png"
    Image.fromarray(quadrants()).save(path)
    rgb = load_unchanged(path)
    assert rgb.dtype == np.uint8 and rgb.shape == (HEIGHT, WIDTH, 3) and rgb.flags.writeable
    np.testing.assert_array_equal(rgb, quadrants())
    rgba = load_unchanged(path, mode="RGBA")
    assert rgba.shape == (HEIGHT, WIDTH, 4) and (rgba[..., 3] == 255).all()
    grey = load_unchanged(path, mode="L")
    assert grey.shape == (HEIGHT, WIDTH)
    with pytest.raises(ValueError, match="mode"):
        load_image(path, mode="BGR")


def test_greyscale(tmp_path):
    values = np.tile(np.arange(0, 256, 4, dtype=np.uint8), (HEIGHT, 1))
    path = tmp_path / "grey.png"
    Image.fromarray(values).save(path)
    rgb = load_unchanged(path)
    for channel in range(3):
        np.testing.assert_array_equal(rgb[..., channel], values)
    np.testing.assert_array_equal(load_unchanged(path, mode="L"), values)


def test_rgba_is_composited_on_white(tmp_path):
    rgba = np.zeros((HEIGHT, WIDTH, 4), np.uint8)
    rgba[:, :32] = (255, 0, 0, 128)  # half-transparent red
    rgba[:, 32:] = (0, 0, 255, 0)  # fully transparent blue
    path = tmp_path / "rgba.png"
    Image.fromarray(rgba).save(path)
    rgb = load_unchanged(path)
    assert np.abs(rgb[0, 0].astype(int) - (255, 127, 127)).max() <= 1
    np.testing.assert_array_equal(rgb[:, 32:], 255)
    np.testing.assert_array_equal(load_unchanged(path, mode="RGBA"), rgba)
    assert (load_unchanged(path, mode="L")[:, 32:] == 255).all()


def test_la_is_composited_on_white(tmp_path):
    la = np.zeros((HEIGHT, WIDTH, 2), np.uint8)
    la[:, :32] = (0, 255)  # opaque black
    la[:, 32:] = (0, 0)  # transparent black
    path = tmp_path / "la.png"
    Image.fromarray(la, mode="LA").save(path)
    rgb = load_unchanged(path)
    np.testing.assert_array_equal(rgb[:, :32], 0)
    np.testing.assert_array_equal(rgb[:, 32:], 255)


def test_palette_with_and_without_transparency(tmp_path):
    indices = np.zeros((HEIGHT, WIDTH), np.uint8)
    indices[:, 32:] = 1
    palette = [0, 0, 0, 200, 30, 10] + [0] * (254 * 3)
    image = Image.fromarray(indices).convert("P")
    image.putpalette(palette)

    opaque = tmp_path / "palette.png"
    image.save(opaque)
    rgb = load_unchanged(opaque)
    np.testing.assert_array_equal(rgb[:, :32], 0)
    np.testing.assert_array_equal(rgb[:, 32:], np.broadcast_to((200, 30, 10), (HEIGHT, 32, 3)))

    transparent = tmp_path / "palette_transparent.png"
    image.save(transparent, transparency=0)
    rgb = load_unchanged(transparent)
    np.testing.assert_array_equal(rgb[:, :32], 255)  # index 0 is transparent: paper white
    np.testing.assert_array_equal(rgb[:, 32:], np.broadcast_to((200, 30, 10), (HEIGHT, 32, 3)))
    assert (load_unchanged(transparent, mode="RGBA")[:, :32, 3] == 0).all()


def test_cmyk_jpeg_with_adobe_marker(tmp_path):
    cmyk = np.zeros((16, 64, 4), np.uint8)
    for block, channel in enumerate(range(4)):
        cmyk[:, block * 16 : (block + 1) * 16, channel] = 255
    path = tmp_path / "cmyk.jpg"
    Image.frombytes("CMYK", (64, 16), cmyk.tobytes()).save(path, "JPEG", quality=95)
    assert b"Adobe" in path.read_bytes()  # PIL writes the inverted-CMYK APP14 marker Photoshop writes
    rgb = load_unchanged(path).astype(int)
    expected = [(0, 255, 255), (255, 0, 255), (255, 255, 0), (0, 0, 0)]  # cyan, magenta, yellow, black
    for block, colour in enumerate(expected):
        assert np.abs(rgb[8, block * 16 + 8] - colour).max() <= 12


def test_sixteen_bit_greyscale_is_scaled_not_clipped(tmp_path):
    values = np.array([[0, 257, 32896, 65535]], dtype=np.uint16).repeat(4, axis=0)
    path = tmp_path / "grey16.png"
    Image.fromarray(values).save(path)
    with Image.open(path) as image:
        assert image.mode.startswith("I")
    grey = load_unchanged(path, mode="L")
    np.testing.assert_array_equal(grey[0], [0, 1, 128, 255])
    np.testing.assert_array_equal(load_unchanged(path)[0, :, 0], [0, 1, 128, 255])


def test_sixteen_bit_rgb_png(tmp_path):
    row = np.array([[0, 32768, 65535], [65535, 0, 32768]], dtype=">u2").tobytes()
    path = tmp_path / "rgb16.png"
    path.write_bytes(png_bytes(2, 1, 16, 2, b"\x00" + row))
    np.testing.assert_array_equal(load_unchanged(path)[0], [[0, 128, 255], [255, 0, 128]])


def test_one_bit(tmp_path):
    bits = np.zeros((HEIGHT, WIDTH), bool)
    bits[:, 32:] = True
    path = tmp_path / "bits.png"
    Image.fromarray(bits).save(path)
    rgb = load_unchanged(path)
    np.testing.assert_array_equal(rgb[:, :32], 0)
    np.testing.assert_array_equal(rgb[:, 32:], 255)


@pytest.mark.parametrize("progressive", [False, True])
def test_truncated_jpeg_raises(tmp_path, progressive):
    noise = np.random.default_rng(0).integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8)
    whole = tmp_path / "whole.jpg"
    Image.fromarray(noise).save(whole, "JPEG", progressive=progressive)
    path = tmp_path / "half.jpg"
    data = whole.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ImageLoadError, match="truncated") as caught:
        load_unchanged(path)
    assert str(path) in str(caught.value)
    assert isinstance(caught.value.__cause__, OSError)


def test_truncated_png_raises(tmp_path):
    noise = np.random.default_rng(1).integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8)
    whole = tmp_path / "whole.png"
    Image.fromarray(noise).save(whole)
    path = tmp_path / "half.png"
    data = whole.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ImageLoadError, match="truncated") as caught:
        load_unchanged(path)
    assert str(path) in str(caught.value) and caught.value.__cause__ is not None


def test_truncation_flag_is_left_false_and_guarded(tmp_path, monkeypatch):
    assert ImageFile.LOAD_TRUNCATED_IMAGES is False
    path = tmp_path / "ok.png"
    Image.fromarray(quadrants()).save(path)
    monkeypatch.setattr(ImageFile, "LOAD_TRUNCATED_IMAGES", True)
    with pytest.raises(RuntimeError, match="LOAD_TRUNCATED_IMAGES"):
        load_image(path)


@pytest.mark.parametrize(
    "name, content, message",
    [
        ("garbage.jpg", np.random.default_rng(2).bytes(4096), "not a recognised image"),
        ("notes.png", b"these are my notes, not a picture\n" * 10, "not a recognised image"),
        ("empty.jpg", b"", "empty file"),
    ],
)
def test_bad_files_raise_naming_the_file(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_bytes(content)
    for read in (load_image, read_image_size):
        with pytest.raises(ImageLoadError, match=message) as caught:
            read(path)
        assert str(path) in str(caught.value)
    assert path.read_bytes() == content


def test_missing_file_and_directory(tmp_path):
    for read in (load_image, read_image_size):
        with pytest.raises(ImageLoadError, match="file not found"):
            read(tmp_path / "missing.jpg")
        with pytest.raises(ImageLoadError, match="directory"):
            read(tmp_path)


def test_too_many_pixels_refused_before_decoding(tmp_path, monkeypatch):
    path = tmp_path / "big.png"
    Image.new("L", (3000, 3000)).save(path)
    decoded = []
    original_load = ImageFile.ImageFile.load
    monkeypatch.setattr(ImageFile.ImageFile, "load", lambda self: decoded.append(self) or original_load(self))
    with pytest.raises(ImageLoadError) as caught:
        load_unchanged(path, max_pixels=1e6)
    message = str(caught.value)
    assert str(path) in message and "3000x3000" in message and "1,000,000" in message
    assert decoded == []
    assert load_image(path, max_pixels=None).shape == (3000, 3000, 3)
    assert decoded  # the spy does see a decode
    assert read_image_size(path) == (3000, 3000)


def test_default_limit_reads_only_the_header(tmp_path):
    # The header claims 12000x10000 (120 MP) over a cut-off zlib stream: decoding would fail as truncated, so a
    # size error proves the refusal came first, and read_image_size never decodes.
    path = tmp_path / "lying_header.png"
    stream = zlib.compress(np.random.default_rng(3).bytes(3 * 12001))
    path.write_bytes(png_bytes(12000, 10000, 8, 0, stream[: len(stream) // 2], compress=False))
    assert 12000 * 10000 > DEFAULT_MAX_PIXELS
    with pytest.raises(ImageLoadError, match="12000x10000") as caught:
        load_unchanged(path)
    assert "truncated" not in str(caught.value)
    assert read_image_size(path) == (12000, 10000)
    with pytest.raises(ImageLoadError, match="corrupt or truncated"):
        load_image(path, max_pixels=None)


def test_pil_decompression_bomb_error_is_converted(tmp_path):
    path = tmp_path / "bomb.png"
    path.write_bytes(png_bytes(40000, 40000, 8, 0, b"\x00" * 40001))  # 1.6 GP: above PIL's own hard limit
    with pytest.raises(ImageLoadError, match="too large") as caught:
        load_image(path, max_pixels=None)
    assert str(path) in str(caught.value)
    assert isinstance(caught.value.__cause__, Image.DecompressionBombError)
