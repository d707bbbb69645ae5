"""Tests of amateur_drawings.segment.image_processing: the reference's masks, the paper preset, crops, input handling,
shape."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pydantic
import pytest
from scipy import ndimage

from amateur_drawings.errors import SegmentationError
from amateur_drawings.images.load import load_image
from amateur_drawings.segment.image_processing import SegmentationParams, SegmentationResult, save_mask_png, segment

REPO_ROOT = Path(__file__).resolve().parents[3]
CHARACTERS = ("char1", "char2", "char3")


def _read_rgba(path: Path) -> np.ndarray:
    return load_image(path, mode="RGBA")


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a > 0, b > 0
    return float((a & b).sum() / (a | b).sum())


def _drawing(scale: float = 1.0, thickness_px: int = 3) -> np.ndarray:
    """Black pen on white paper, 200 x 240 px times ``scale``: hollow head and body, arms and legs as lines."""
    image = np.full((round(240 * scale), round(200 * scale), 3), 255, np.uint8)

    def at(x: float, y: float) -> tuple[int, int]:
        return round(x * scale), round(y * scale)

    black = (0, 0, 0)
    cv2.circle(image, at(100, 50), round(25 * scale), black, thickness_px)
    cv2.rectangle(image, at(75, 75), at(125, 150), black, thickness_px)
    limbs = (((75, 90), (40, 130)), ((125, 90), (160, 130)), ((85, 150), (70, 210)), ((115, 150), (130, 210)))
    for start, end in limbs:
        cv2.line(image, at(*start), at(*end), black, thickness_px + 1)
    return image


# --- the reference's masks -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", CHARACTERS)
def test_default_reproduces_reference_mask(name: str, sample_data_dir: Path) -> None:
    folder = sample_data_dir / "characters" / name
    texture = _read_rgba(folder / "texture.png")
    expected = load_image(folder / "mask.png", mode="L")

    result = segment(texture)

    assert result.mask.shape == expected.shape
    assert _iou(result.mask, expected) >= 0.99
    assert result.area_px == int(np.count_nonzero(result.mask))


def test_default_is_reference_preset() -> None:
    assert SegmentationParams() == SegmentationParams.reference()
    assert SegmentationParams.reference().resize_width_px is None
    assert SegmentationParams.reference().grayscale == "min_channel"


# --- the paper preset ----------------------------------------------------------------------------------------------


def test_paper_preset_values() -> None:
    paper = SegmentationParams.paper()
    assert (paper.resize_width_px, paper.threshold_block_size_px, paper.threshold_offset_c) == (400, 17, 115.0)
    assert paper.grayscale == "luminance"


# The paper's C = 115 only keeps pixels 115 levels darker than their 17 px neighbourhood: thin, black lines.
@pytest.mark.parametrize(("scale", "thickness_px"), [(1.0, 1), (4.0, 4)])
def test_paper_preset_returns_mask_at_input_resolution(scale: float, thickness_px: int) -> None:
    image = _drawing(scale=scale, thickness_px=thickness_px)
    height, width = image.shape[:2]
    assert width != SegmentationParams.paper().resize_width_px, "the test must exercise the resize"

    result = segment(image, SegmentationParams.paper())

    assert result.mask.shape == (height, width)
    assert result.mask.dtype == np.uint8
    assert set(np.unique(result.mask)) <= {0, 255}
    assert result.mask[round(50 * scale), round(100 * scale)] == 255, "inside the hollow head"
    assert result.mask[round(110 * scale), round(100 * scale)] == 255, "inside the hollow body"
    assert result.mask[height - 5, 5] == 0
    assert ndimage.label(result.mask > 0, structure=np.ones((3, 3)))[1] == 1
    assert _iou(result.mask, segment(image).mask) >= 0.85


def test_resize_mask_is_scaled_back_into_place() -> None:
    small = _drawing()
    large = cv2.resize(small, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
    params = SegmentationParams.reference().model_copy(update={"resize_width_px": small.shape[1]})

    result = segment(large, params)

    expected = cv2.resize(segment(small).mask, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
    assert result.mask.shape == large.shape[:2]
    assert _iou(result.mask, expected) >= 0.97


# --- choice of region ----------------------------------------------------------------------------------------------


def test_hollow_outline_beats_solid_blob_with_more_ink() -> None:
    image = np.full((300, 500, 3), 255, np.uint8)
    cv2.circle(image, (130, 150), 100, (0, 0, 0), 2)  # ~1,300 ink pixels, ~31,000 filled
    cv2.rectangle(image, (330, 80), (450, 200), (0, 0, 0), -1)  # ~14,600 ink pixels, all filled
    result = segment(image)
    assert result.mask[150, 130] == 255
    assert result.mask[140, 390] == 0


def test_background_flood_is_4_connected_by_default() -> None:
    # A diamond of 1-px, 8-connected lines: only diagonal steps join its pixels, so an 8-connected flood leaks
    # into the interior (and with 4-connected figures the outline no longer encloses a hole either).
    image = np.full((200, 200), 255, np.uint8)
    corners = np.array([[100, 20], [180, 100], [100, 180], [20, 100]], np.int32)
    cv2.polylines(image, [corners], isClosed=True, color=0, thickness=1, lineType=cv2.LINE_8)
    no_morphology = SegmentationParams.reference().model_copy(update={"close_iterations": 0, "dilate_iterations": 0})

    assert segment(image, no_morphology).mask[100, 100] == 255
    leaky = no_morphology.model_copy(update={"flood_connectivity": 8, "figure_connectivity": 4})
    assert segment(image, leaky).mask[100, 100] == 0


# --- crops ---------------------------------------------------------------------------------------------------------


def test_bbox_segments_only_the_crop_and_pastes_it_back() -> None:
    page = np.full((500, 700, 3), 255, np.uint8)
    page[100:340, 300:500] = _drawing()
    cv2.rectangle(page, (20, 20), (250, 480), (0, 0, 0), 3)  # a bigger figure outside the box

    box = (290, 90, 220, 260)
    result = segment(page, bbox_xywh=box)
    alone = segment(page[90:350, 290:510])

    assert result.mask.shape == page.shape[:2]
    assert result.bounding_box_xywh == box
    outside = np.ones(page.shape[:2], bool)
    outside[90:350, 290:510] = False
    assert not result.mask[outside].any()
    np.testing.assert_array_equal(result.mask[90:350, 290:510], alone.mask)
    np.testing.assert_allclose(result.polygon, alone.polygon + [290, 90])
    assert result.area_px == alone.area_px


def test_fractional_bbox_is_rounded_to_pixel_edges() -> None:
    page = np.full((300, 300, 3), 255, np.uint8)
    page[30:270, 50:250] = _drawing()
    result = segment(page, bbox_xywh=(40.4, 20.6, 219.8, 259.3))
    assert result.bounding_box_xywh == (40, 21, 220, 259)


@pytest.mark.parametrize("box", [(-1, 0, 10, 10), (0, 0, 301, 10), (10, 10, 0, 5), (290, 290, 20, 20), (0, 0, 10)])
def test_bbox_outside_image_is_rejected(box: tuple) -> None:
    with pytest.raises(ValueError, match="bbox_xywh"):
        segment(np.full((300, 300, 3), 255, np.uint8), bbox_xywh=box)


# --- inputs --------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("fill", [255, 0, 128])
def test_blank_image_raises_segmentation_error(fill: int) -> None:
    with pytest.raises(SegmentationError, match="no figure found"):
        segment(np.full((200, 200, 3), fill, np.uint8))


@pytest.mark.parametrize("dtype", [np.float32, np.uint16, np.int64, bool])
def test_wrong_dtype_is_rejected(dtype: type) -> None:
    with pytest.raises(TypeError, match="uint8"):
        segment(np.zeros((50, 50, 3), dtype))


@pytest.mark.parametrize("shape", [(50,), (50, 50, 2), (50, 50, 5), (2, 50, 50, 3), (0, 50, 3)])
def test_wrong_shape_is_rejected(shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match="image"):
        segment(np.zeros(shape, np.uint8))


def test_non_array_is_rejected() -> None:
    with pytest.raises(TypeError, match="numpy array"):
        segment([[0, 1], [1, 0]])  # type: ignore[arg-type]


def test_gray_and_rgb_inputs_agree() -> None:
    rgb = _drawing()
    gray = rgb[:, :, 0].copy()
    np.testing.assert_array_equal(segment(gray).mask, segment(rgb).mask)
    np.testing.assert_array_equal(segment(gray[:, :, None]).mask, segment(rgb).mask)


def test_opaque_rgba_matches_rgb_and_transparent_ink_is_ignored() -> None:
    rgb = np.full((240, 400, 3), 255, np.uint8)
    rgb[:, :200] = _drawing()
    cv2.rectangle(rgb, (230, 20), (390, 220), (0, 0, 0), 3)  # a bigger outline on the right
    rgba = np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)])
    np.testing.assert_array_equal(segment(rgba).mask, segment(rgb).mask)
    assert segment(rgba).mask[120, 310] == 255

    rgba[:, 200:, 3] = 0  # the bigger outline becomes fully transparent: blank paper
    result = segment(rgba)
    assert not result.mask[:, 200:].any()
    assert result.mask[50, 100] == 255


def test_luminance_and_min_channel_differ_on_a_colour_line() -> None:
    image = np.full((200, 200, 3), 255, np.uint8)
    cv2.circle(image, (100, 100), 60, (255, 255, 200), 3)  # pale yellow: dark only in the blue channel
    assert segment(image).mask[100, 100] == 255
    with pytest.raises(SegmentationError):
        segment(image, SegmentationParams.reference().model_copy(update={"grayscale": "luminance"}))


# --- shape of the result -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", CHARACTERS)
def test_single_polygon_on_mask_boundary_without_holes(name: str, sample_data_dir: Path) -> None:
    result = segment(_read_rgba(sample_data_dir / "characters" / name / "texture.png"))
    mask = result.mask > 0

    assert ndimage.label(mask, structure=np.ones((3, 3)))[1] == 1
    assert np.array_equal(ndimage.binary_fill_holes(mask), mask)

    polygon = result.polygon
    assert polygon.ndim == 2 and polygon.shape[1] == 2 and len(polygon) >= 3
    xs, ys = polygon[:, 0].astype(int), polygon[:, 1].astype(int)
    assert np.all(mask[ys, xs]), "every polygon vertex is a figure pixel"
    padded = np.pad(mask, 1)
    has_background_neighbour = (
        ~padded[ys, xs + 1] | ~padded[ys + 2, xs + 1] | ~padded[ys + 1, xs] | ~padded[ys + 1, xs + 2]
    )
    assert np.all(has_background_neighbour), "every polygon vertex lies on the boundary"
    filled = np.zeros(mask.shape, np.uint8)
    cv2.fillPoly(filled, [polygon.astype(np.int32)], 255)
    assert _iou(filled, result.mask) >= 0.999, "the polygon outlines the whole mask"


def test_result_is_an_immutable_value() -> None:
    result = segment(_drawing())
    assert isinstance(result, SegmentationResult)
    with pytest.raises(ValueError):
        result.mask[0, 0] = 255
    with pytest.raises(AttributeError):
        result.area_px = 0  # type: ignore[misc]


# --- params --------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "update",
    [{"threshold_block_size_px": 16}, {"threshold_block_size_px": 1}, {"kernel_size_px": 4}, {"border_seed_step_px": 0},
     {"grayscale": "average"}, {"resize_width_px": 0}, {"flood_connectivity": 6}, {"unknown_key": 1}],
)
def test_invalid_params_are_rejected(update: dict) -> None:
    with pytest.raises(pydantic.ValidationError):
        SegmentationParams(**update)


def test_params_are_frozen() -> None:
    with pytest.raises(pydantic.ValidationError):
        SegmentationParams.paper().threshold_offset_c = 8.0  # type: ignore[misc]


# --- saving --------------------------------------------------------------------------------------------------------


def test_save_mask_png_round_trips(tmp_path: Path) -> None:
    result = segment(_drawing())
    target = tmp_path / "out" / "mask.png"
    save_mask_png(target, result.mask)
    np.testing.assert_array_equal(cv2.imread(str(target), cv2.IMREAD_UNCHANGED), result.mask)
    save_mask_png(target, result.mask > 0)  # bool works too, and overwrites atomically
    np.testing.assert_array_equal(cv2.imread(str(target), cv2.IMREAD_UNCHANGED), result.mask)
    assert sorted(p.name for p in target.parent.iterdir()) == ["mask.png"]


def test_save_mask_png_rejects_non_masks(tmp_path: Path) -> None:
    with pytest.raises(ValueError):
        save_mask_png(tmp_path / "m.png", np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(TypeError):
        save_mask_png(tmp_path / "m.png", np.zeros((4, 4), np.float32))
    assert not list(tmp_path.iterdir())
