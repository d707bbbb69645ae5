"""Every limit on a size, count or product that sets an allocation, in one place, and the checks that apply them.

Files a command reads are data (annotation files, CVAT / Label Studio exports, character folders, scene configs,
BVH clips, ONNX metadata): a few hundred bytes must not make the toolkit ask for gigabytes, wrap a 32-bit product
in pycocotools or spin for hours. Each reader checks the numbers it was given against these limits *before* it
allocates, and refuses with a :class:`LimitError` naming the file, the field and the limit. The limits are far
above any real input (the largest real photo we know of is 200 MP; the reference's scenes are 500x500 and its
clips under 10,000 frames) and are listed, with the reasons, in the safety documentation.
"""

from __future__ import annotations

import math

from amateur_drawings.errors import AmateurDrawingsError

#: The longest side of an image, mask or rendered frame: GIF stores sides in 16 bits, and pycocotools' and
#: OpenCV's rasterisers index rows and columns with 32-bit integers.
MAX_SIDE_PX = 65_535
#: The most pixels a recorded image (COCO ``width * height``, CVAT / Label Studio sizes, an RLE ``size``) may have:
#: 2^28 = 268 M pixels, a 268 MB bool mask; pycocotools' polygon rasteriser overflows its 32-bit arithmetic above
#: 2^31 (its scaled edge coordinates are ``5 * side``).
MAX_IMAGE_PIXELS = 2 ** 28
#: The most pixels of one rendered animation frame (window, ``--max-size`` squared): 2^25 = 33.5 M pixels, an 8K
#: frame (7680x4320 is 33.2 M), 128 MiB of RGBA.
MAX_FRAME_PIXELS = 2 ** 25
#: The most frames one animation writes (an hour at 25 fps is 90,000).
MAX_OUTPUT_FRAMES = 100_000
#: The most bytes of RGBA frames one clip may hold in memory (frames x width x height x 4).
MAX_CLIP_BYTES = 4 * 2 ** 30
#: The most mesh vertices x output frames one animation deforms (the deformed clip is held as float64 pairs:
#: 2^26 of them is 1 GiB; char1's 1,991 vertices x 5 minutes at 25 fps is 15 M).
MAX_FRAME_VERTICES = 2 ** 26
#: Output frame rates (``--fps``, ``1 / FRAME_TIME``): a GIF delay is at most 655.35 s; above 1,000 fps no player
#: shows the frames.
MIN_FPS, MAX_FPS = 0.01, 1000.0
#: BVH clips: joints, tree depth, and joints x frames. Forward kinematics peaks at about 400 bytes per joint and
#: frame (measured: 1,024 joints x 4,000 frames took 1.6 GB over the parsed clip, and 30 s at load 28), so 2^20 of
#: them is about 420 MB; 100 joints x 10,000 frames (under 3 minutes at 60 fps) fit, zombie.bvh is 23 k.
MAX_BVH_JOINTS = 4_096
#: A character's joints (``char_cfg.yaml``): the reference's six-armed figure has 27; ordering parents first is
#: quadratic in the worst case (3,000 joints listed children first took 23 s).
MAX_CHARACTER_JOINTS = 1_024
MAX_BVH_DEPTH = 256
MAX_BVH_JOINT_FRAMES = 2 ** 20
#: The most bytes of a BVH file, checked before it is read whole: 2^27 = 128 MiB. A clip at the joint-frame limit
#: with six channels a joint and each value in 20 characters is 122 MB, the shipped clips at most 0.55 MB; reading
#: and parsing peaks at 8.4x the file (973 MiB for that clip: ``bench/bench_bvh_memory.py``).
MAX_BVH_FILE_BYTES = 2 ** 27
#: YAML: the most nodes aliases may add to a document by repeating what they point at (a "billion laughs" file
#: of nine lines adds 387 M); configs that use anchors for a few shared blocks add hundreds.
MAX_YAML_ALIAS_NODES = 100_000
#: YAML: the deepest nesting of lists and mappings (configs nest a few levels; PyYAML's scanner is quadratic in the
#: depth of ``[[[[...``, and its composer recurses).
MAX_YAML_DEPTH = 100
#: The most bytes of a JSON or XML file read whole (Label Studio and CVAT exports, results files, split manifests,
#: decision exports, records): 2^28 = 256 MiB, read into memory and parsed there (Python's objects take about ten
#: times the text). The real drawings' COCO file of 178k annotations is not read whole: the COCO reader streams it
#: and holds at most this many characters of one value at a time.
MAX_JSON_FILE_BYTES = 2 ** 28
#: A model's input tensor (ONNX metadata ``input_size_wh``): each side and the pixels of one input.
MAX_MODEL_INPUT_PIXELS = 2 ** 26
#: A fixed-size detector's input (ONNX metadata ``input_hw``, ``export --fixed-size``): each side a multiple of 32
#: (what torchvision pads its resized image to) up to 2,048 px (the paper's 1,333-px long side fits); 2048 x 2048 is
#: 50 MB of float32 input.
FIXED_INPUT_MULTIPLE_PX, MAX_FIXED_INPUT_SIDE_PX = 32, 2048


class LimitError(AmateurDrawingsError):
    """An input asks for more than a documented limit (the message names the file, the field and the limit)."""


def check_image_size(width: object, height: object, where: str, what: str = "image") -> tuple[int, int]:
    """``(width, height)`` as ints when both are integers in 1..:data:`MAX_SIDE_PX` and their product is at most
    :data:`MAX_IMAGE_PIXELS`; else :class:`LimitError` naming ``where``."""
    sides = []
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                isinstance(value, int) or (math.isfinite(value) and value.is_integer())):
            raise LimitError(f"{where}: {what} {name} must be a whole number, got {value!r}")
        value = int(value)
        if not 1 <= value <= MAX_SIDE_PX:
            raise LimitError(f"{where}: {what} {name} {value} is outside 1..{MAX_SIDE_PX:,} px (the limit on a side)")
        sides.append(value)
    if sides[0] * sides[1] > MAX_IMAGE_PIXELS:
        raise LimitError(f"{where}: {what} {sides[0]}x{sides[1]} = {sides[0] * sides[1]:,} pixels is above the limit "
                         f"of {MAX_IMAGE_PIXELS:,} (2^28)")
    return sides[0], sides[1]


def check_frame_size(width: int, height: int, where: str) -> None:
    """A rendered frame's size: sides 1..:data:`MAX_SIDE_PX`, at most :data:`MAX_FRAME_PIXELS` pixels."""
    if not (1 <= width <= MAX_SIDE_PX and 1 <= height <= MAX_SIDE_PX):
        raise LimitError(f"{where}: a {width}x{height} frame: each side must be 1..{MAX_SIDE_PX:,} px")
    if width * height > MAX_FRAME_PIXELS:
        raise LimitError(f"{where}: a {width}x{height} frame = {width * height:,} pixels is above the limit of "
                         f"{MAX_FRAME_PIXELS:,} (2^25) pixels a frame")


def check_fps(fps: object, where: str) -> float:
    """A frame rate: a finite number in :data:`MIN_FPS`..:data:`MAX_FPS`."""
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps):
        raise LimitError(f"{where}: frame rate must be a finite number, got {fps!r}")
    if not MIN_FPS <= fps <= MAX_FPS:
        raise LimitError(f"{where}: frame rate {fps:g} fps is outside {MIN_FPS:g}..{MAX_FPS:g}")
    return float(fps)


def check_frame_count(frames: int, width: int, height: int, where: str, kept: bool = True) -> None:
    """A clip of ``frames`` frames of ``width x height`` RGBA: at most :data:`MAX_OUTPUT_FRAMES` frames and, when
    the frames are ``kept`` in memory (not streamed to the writers), :data:`MAX_CLIP_BYTES` bytes."""
    if frames > MAX_OUTPUT_FRAMES:
        raise LimitError(f"{where}: {frames:,} output frames is above the limit of {MAX_OUTPUT_FRAMES:,} (shorten the "
                         f"clip, lower the frame rate or pass --max-frames)")
    if kept and frames * width * height * 4 > MAX_CLIP_BYTES:
        raise LimitError(f"{where}: {frames:,} frames of {width}x{height} RGBA = {frames * width * height * 4:,} bytes "
                         f"is above the limit of {MAX_CLIP_BYTES:,} bytes a clip (lower the size or the frame rate, "
                         f"or pass --max-frames)")


def check_deformation(frames: int, vertices: int, where: str) -> None:
    """``frames`` output frames of a ``vertices``-vertex mesh: at most :data:`MAX_FRAME_VERTICES`."""
    if frames * vertices > MAX_FRAME_VERTICES:
        raise LimitError(f"{where}: {frames:,} frames x {vertices:,} mesh vertices = {frames * vertices:,} is above "
                         f"the limit of {MAX_FRAME_VERTICES:,} vertex-frames (pass --max-frames or lower the rate)")


def checked_int(value: object, where: str, low: int, high: int) -> int:
    """``value`` as an int when it is a whole number in ``low..high``; else :class:`LimitError` naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            isinstance(value, int) or (math.isfinite(value) and value.is_integer())):
        raise LimitError(f"{where}: expected a whole number, got {value!r}")
    if not low <= value <= high:
        raise LimitError(f"{where}: {int(value):,} is outside {low:,}..{high:,}")
    return int(value)
