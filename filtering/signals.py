"""Per-image signals for near-duplicates and out-of-domain scores, computed from the file alone (no training).

For every embedded row (its whole image, not the uploader's box, so that byte-identical uploads agree even when
each uploader drew another box):

- ``sha256``: the file's bytes (exact copies);
- ``phash`` ``(N, 8)`` uint8: OpenCV's perceptual hash (``cv2.img_hash.PHash``: the sign of the 8 x 8 lowest
  DCT frequencies of a 32 x 32 grey thumbnail) of the central ``centre_crop`` of the image;
- ``phash_variants`` ``(N, V, 8)``: the same hash of the image turned by each of ``rotations_deg``, of a
  tighter centre crop and of the image turned by each of ``quarter_turns`` right angles (a photo saved sideways
  or upside down): a rotated or cropped re-upload is within a few bits of one variant of its original (the
  rotation- and crop-tolerant distance is the minimum over the variants of either image);
- ``ink_phash`` ``(N, 8)`` and ``ink_variants`` ``(N, V, 8)``: the same hashes of the image's ink (how much
  darker each pixel is than its lit surroundings), so that the strokes, not the bright page on a table that every
  photo of a drawing shares, decide the hash;
- ``orb_points`` ``(N, K, 2)`` float32, ``orb_descriptors`` ``(N, K, 32)`` uint8 and ``orb_count`` ``(N,)``:
  up to ``K`` ORB key points (OpenCV) at :data:`ORB_LONG_SIDE_PX`, for the geometric verification of candidate
  pairs (:func:`verified_matches`: matches consistent with one homography survive rotation, crop, perspective
  and a photo of a screen);
- ``statistics`` ``(N, F)`` float32: colour, ink, flatness, edge and gradient-orientation statistics of the
  whole image (:data:`STATISTIC_NAMES`), for the out-of-domain classifier: paper with strokes differs from
  photographs, screenshots, documents and printed cartoons in these;
- ``quality`` ``(N,)``: how good a copy is, to keep the best one of a duplicate group (:func:`copy_quality`:
  resolution, sharpness, detail at the file's own resolution, less penalties for a screen's dark bezel and
  moiré).

The block-mean and colour-moment hashes (``cv2.img_hash``) were computed here too until no stage read them (a fifth
of this stage's CPU, the colour moments 3 ms an image). Rows whose file cannot be read get zero hashes and NaN statistics and are listed in ``failures``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path

import cv2
import numpy as np
from amateur_drawings.util.progress import progress_bar

from amateur_drawings.errors import ImageLoadError
from amateur_drawings.util.fileio import atomic_path, atomic_write_json, read_json_file
from amateur_drawings.images.load import load_image
from filtering.config import EngineConfig
from filtering.engine import run_shards

logger = logging.getLogger(__name__)

SIGNALS_FILE = "signals.json"
ARRAYS = ("phash", "phash_variants", "ink_phash", "ink_variants", "statistics",
          "quality", "orb_points", "orb_descriptors", "orb_count")
ORB_FEATURES = 300
ORB_LONG_SIDE_PX = 256
ROTATIONS_DEG = (-8.0, -4.0, 4.0, 8.0)
#: Right-angle turns (counter-clockwise quarter turns, ``np.rot90``) hashed as variants after the small rotations
#: and the tight crop: a copy turned by 90, 180 or 270 degrees is a candidate like a copy turned by 8 (ORB, which
#: verifies the pair, is rotation-invariant already).
QUARTER_TURNS = (1, 2, 3)
CENTRE_CROP = 0.9
TIGHT_CROP = 0.75
ANALYSIS_LONG_SIDE_PX = 128
#: Weights of :func:`copy_quality`'s terms (resolution, sharpness, native detail, dark border, periodicity),
#: chosen on the calibration stream (seed 0, 1,000 at 192 px), together with
#: :data:`filtering.copy_choice.COVERAGE_WEIGHT`, for the share of its true duplicate groups whose best-scored copy is the
#: original or an exact copy: 0.82 with resolution and sharpness alone, 0.91 with these
#: (:func:`filtering.calibrate.calibrate_copy_weights`, ``amateur-drawings filter calibrate ... --copy-weights``).
QUALITY_WEIGHTS = {"resolution": 1.0, "sharpness": 1.0, "detail": 0.5, "dark_border": 2.0, "periodicity": 0.5}
_HUE_BINS, _SAT_BINS, _VAL_BINS, _ORIENTATION_BINS = 12, 8, 8, 8
STATISTIC_NAMES: tuple[str, ...] = (
    *(f"hue_{i}" for i in range(_HUE_BINS)), *(f"saturation_{i}" for i in range(_SAT_BINS)),
    *(f"value_{i}" for i in range(_VAL_BINS)), "paper_fraction", "dark_fraction", "mean_saturation",
    "top1_colour_fraction", "top3_colour_fraction", "distinct_colours", "edge_density", "gradient_mean",
    "gradient_std", "laplacian_log_std", "noise_level", "flat_fraction", "ink_fraction", "ink_saturation",
    "ink_darkness", *(f"orientation_{i}" for i in range(_ORIENTATION_BINS)), "axis_aligned_fraction",
    "aspect_log", "row_profile_std", "column_profile_std")

_phash = cv2.img_hash.PHash.create()
_orb = cv2.ORB_create(nfeatures=ORB_FEATURES, fastThreshold=10)


def _centre(image: np.ndarray, fraction: float) -> np.ndarray:
    height, width = image.shape[:2]
    dy, dx = int(height * (1 - fraction) / 2), int(width * (1 - fraction) / 2)
    return image[dy:height - dy, dx:width - dx]


def _rotated(image: np.ndarray, angle_deg: float) -> np.ndarray:
    height, width = image.shape[:2]
    affine = cv2.getRotationMatrix2D((width / 2, height / 2), angle_deg, 1.0)
    return cv2.warpAffine(image, affine, (width, height), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def ink(grey: np.ndarray) -> np.ndarray:
    """``(H, W)`` uint8: how much darker each pixel is than the brightest of its neighbourhood, smoothed (the
    paper's local light), stretched: strokes bright, page and even light black."""
    grey = grey.astype(np.float32)
    background = cv2.GaussianBlur(cv2.dilate(grey, np.ones((7, 7), np.uint8)), (0, 0), 4)
    return np.clip((background - grey) * 3, 0, 255).astype(np.uint8)


def _hash_and_variants(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    variants = [_centre(_rotated(image, angle), CENTRE_CROP) for angle in ROTATIONS_DEG] + \
        [_centre(image, TIGHT_CROP)] + \
        [_centre(np.ascontiguousarray(np.rot90(image, turns)), CENTRE_CROP) for turns in QUARTER_TURNS]
    return _phash.compute(_centre(image, CENTRE_CROP))[0], np.stack([_phash.compute(v)[0] for v in variants])


def image_hashes(bgr: np.ndarray) -> dict[str, np.ndarray]:
    """The hashes of one ``(H, W, 3)`` uint8 BGR image (OpenCV's channel order), at the analysis size."""
    phash, variants = _hash_and_variants(bgr)
    ink_phash, ink_variants = _hash_and_variants(ink(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)))
    return {"phash": phash, "phash_variants": variants, "ink_phash": ink_phash, "ink_variants": ink_variants}


def orb_features(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Up to :data:`ORB_FEATURES` ORB key points of the image at :data:`ORB_LONG_SIDE_PX` (contrast-equalised
    grey): ``(K, 2)`` float32 positions and ``(K, 32)`` uint8 descriptors."""
    height, width = rgb.shape[:2]
    scale = ORB_LONG_SIDE_PX / max(height, width)
    grey = cv2.cvtColor(cv2.resize(rgb, (max(8, int(width * scale)), max(8, int(height * scale))),
                                   interpolation=cv2.INTER_AREA), cv2.COLOR_RGB2GRAY)
    keypoints, descriptors = _orb.detectAndCompute(cv2.createCLAHE(2.0, (4, 4)).apply(grey), None)
    if descriptors is None:
        return np.zeros((0, 2), np.float32), np.zeros((0, 32), np.uint8)
    return np.float32([k.pt for k in keypoints]).reshape(-1, 2), descriptors


def analysis_size(rgb: np.ndarray) -> np.ndarray:
    """The image at :data:`ANALYSIS_LONG_SIDE_PX` on its long side (every signal but the file hash is computed
    at this common scale)."""
    height, width = rgb.shape[:2]
    scale = ANALYSIS_LONG_SIDE_PX / max(height, width)
    return cv2.resize(rgb, (max(8, int(round(width * scale))), max(8, int(round(height * scale)))),
                      interpolation=cv2.INTER_AREA)


def image_statistics(small: np.ndarray, width: int, height: int) -> tuple[np.ndarray, float]:
    """``(F,)`` float32 statistics (:data:`STATISTIC_NAMES`) of an RGB image of ``width`` x ``height`` pixels,
    given at the analysis size (:func:`analysis_size`), and its quality (log of the resolution's square root
    plus log sharpness at the common scale)."""
    hsv = cv2.cvtColor(small, cv2.COLOR_RGB2HSV).reshape(-1, 3).astype(np.float32)
    hue, sat, val = hsv[:, 0] / 180.0, hsv[:, 1] / 255.0, hsv[:, 2] / 255.0
    count = float(len(hue))
    hue_hist = np.histogram(hue, _HUE_BINS, (0, 1), weights=sat)[0] / count
    sat_hist = np.histogram(sat, _SAT_BINS, (0, 1))[0] / count
    val_hist = np.histogram(val, _VAL_BINS, (0, 1))[0] / count
    grey = cv2.cvtColor(small, cv2.COLOR_RGB2GRAY).astype(np.float32)
    # Paper: the bright, unsaturated background of the page (after a local light normalisation, so a shaded
    # photo of a sheet still counts); ink: pixels clearly darker than their surroundings.
    background = cv2.resize(cv2.GaussianBlur(cv2.resize(grey, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA),
                                             (0, 0), 2), grey.shape[::-1], interpolation=cv2.INTER_LINEAR)
    relative = grey - background
    ink = relative < -20
    paper_fraction = float(np.mean((val > 0.55) & (sat < 0.25)))
    pixels = small.reshape(-1, 3)
    quantised = (pixels[:, 0] >> 4).astype(np.int32) * 256 + (pixels[:, 1] >> 4) * 16 + (pixels[:, 2] >> 4)
    counts = np.sort(np.bincount(quantised, minlength=4096))[::-1] / count
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3)
    magnitude = np.hypot(gx, gy)
    strong = magnitude > 40
    angle = np.mod(np.arctan2(gy, gx), np.pi)
    orientation = np.histogram(angle[strong], _ORIENTATION_BINS, (0, np.pi), weights=magnitude[strong])[0]
    orientation = orientation / max(float(orientation.sum()), 1e-6)
    axis_aligned = float(np.mean(np.minimum(np.abs(angle[strong] - np.pi / 2),
                                            np.minimum(angle[strong], np.pi - angle[strong])) < 0.05)) \
        if strong.any() else 0.0
    laplacian = cv2.Laplacian(grey, cv2.CV_32F)
    high_pass = grey - cv2.GaussianBlur(grey, (0, 0), 1.0)
    flat = magnitude < 4
    ink_pixels = small[ink]
    ink_hsv = hsv[ink.reshape(-1)]
    values = [
        *hue_hist, *sat_hist, *val_hist, paper_fraction, float(np.mean(val < 0.2)), float(sat.mean()),
        float(counts[0]), float(counts[:3].sum()), float(np.mean(counts > 1e-3)) * 10,
        float(np.mean(cv2.Canny(small, 60, 150) > 0)), float(magnitude.mean() / 100), float(magnitude.std() / 100),
        float(np.log1p(laplacian.std())), float(np.median(np.abs(high_pass))), float(np.mean(flat)),
        float(np.mean(ink)), float(ink_hsv[:, 1].mean() / 255) if len(ink_pixels) else 0.0,
        float(-relative[ink].mean() / 100) if len(ink_pixels) else 0.0,
        *orientation, axis_aligned, float(np.log(width / height)),
        float(grey.mean(axis=1).std() / 64), float(grey.mean(axis=0).std() / 64)]
    quality = 0.5 * float(np.log(width * height)) + float(np.log1p(laplacian.std()))
    return np.asarray(values, np.float32), quality


def copy_terms(rgb: np.ndarray) -> dict[str, float]:
    """What tells an original upload from a re-upload of it, measured on the file's own pixels ``(H, W, 3)``:

    - ``detail``: log mean absolute difference between the image and itself halved and re-enlarged (an upscaled,
      re-photographed or rotated copy has no detail in its top octave; the resolution alone would prefer it);
    - ``dark_border``: the share of near-black pixels in a ring of 4% of the short side (a photo of a screen shows
      its bezel);
    - ``periodicity``: log of the strongest to the mean spectral magnitude of the high-passed image (moiré
      fringes of a photographed screen, regular JPEG block edges)."""
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
    height, width = grey.shape
    halved = cv2.resize(cv2.resize(grey, (max(1, width // 2), max(1, height // 2)), interpolation=cv2.INTER_AREA),
                        (width, height), interpolation=cv2.INTER_LINEAR)
    border = max(2, int(0.04 * min(height, width)))
    ring = np.concatenate([grey[:border].ravel(), grey[-border:].ravel(), grey[:, :border].ravel(),
                           grey[:, -border:].ravel()])
    high_pass = grey - cv2.GaussianBlur(grey, (0, 0), 2)
    spectrum = np.abs(np.fft.rfft2(high_pass[:256, :256]))
    spectrum[:3, :3] = 0
    return {"detail": float(np.log(np.abs(grey - halved).mean() + 1e-3)),
            "dark_border": float(np.mean(ring < 60)),
            "periodicity": float(np.log(spectrum.max() / (spectrum.mean() + 1e-6) + 1e-6))}


def copy_quality(rgb: np.ndarray, sharpness_quality: float) -> float:
    """The score by which the kept copy of a duplicate group is chosen (highest kept): ``sharpness_quality`` (half
    the log pixel count plus the log Laplacian spread at the analysis size, :func:`image_statistics`) plus the
    weighted :func:`copy_terms` (:data:`QUALITY_WEIGHTS`)."""
    terms = copy_terms(rgb)
    weights = QUALITY_WEIGHTS
    return float(sharpness_quality + weights["detail"] * terms["detail"]
                 - weights["dark_border"] * terms["dark_border"] - weights["periodicity"] * terms["periodicity"])


def _empty_arrays(count: int) -> dict[str, np.ndarray]:
    variants = len(ROTATIONS_DEG) + 1 + len(QUARTER_TURNS)
    return {"phash": np.zeros((count, 8), np.uint8), "phash_variants": np.zeros((count, variants, 8), np.uint8),
            "ink_phash": np.zeros((count, 8), np.uint8), "ink_variants": np.zeros((count, variants, 8), np.uint8),
            "orb_points": np.zeros((count, ORB_FEATURES, 2), np.float32),
            "orb_descriptors": np.zeros((count, ORB_FEATURES, 32), np.uint8), "orb_count": np.zeros(count, np.int32),
            "statistics": np.full((count, len(STATISTIC_NAMES)), np.nan, np.float32),
            "quality": np.full(count, -np.inf, np.float32)}


def signals_of_files(images_dir: str | os.PathLike, names: list[str],
                     bar=None) -> tuple[dict[str, np.ndarray], list[str | None], list[dict]]:
    """The arrays of ``names`` (one row per file), their SHA-256 (None: unreadable) and the failures: one chunk's
    task, wherever it runs (:mod:`filtering.engine`); ``bar`` is advanced per file when given."""
    arrays = _empty_arrays(len(names))
    sha: list[str | None] = []
    failures = []
    for index, name in enumerate(names):
        if bar is not None:
            bar.update(1)
        path = Path(images_dir) / name
        try:
            rgb = load_image(path)
            data = path.read_bytes()
        except (ImageLoadError, OSError) as error:
            logger.warning("signals: skipped unreadable image: %s", error)
            failures.append({"file_name": name, "error": str(error)})
            sha.append(None)
            continue
        sha.append(hashlib.sha256(data).hexdigest())
        small = analysis_size(rgb)
        arrays["statistics"][index], sharpness_quality = image_statistics(small, rgb.shape[1], rgb.shape[0])
        arrays["quality"][index] = copy_quality(rgb, sharpness_quality)
        for key, value in image_hashes(np.ascontiguousarray(small[..., ::-1])).items():
            arrays[key][index] = value
        points, descriptors = orb_features(rgb)
        arrays["orb_points"][index, :len(points)] = points
        arrays["orb_descriptors"][index, :len(points)] = descriptors
        arrays["orb_count"][index] = len(points)
    return arrays, sha, failures


def compute_signals(images_dir: str | os.PathLike, entries: list[dict], out_dir: str | os.PathLike,
                    progress: bool = True, chunk_files: int = 2048,
                    max_chunks_this_call: int | None = None, engine: EngineConfig | None = None) -> dict | None:
    """Signals of every manifest entry's file (once per file), written to ``out_dir`` (``signals.json`` with the
    per-row ``sha256`` and failures, one ``.npy`` per array of :data:`ARRAYS`, rows in manifest order). A folder
    that already holds the signals of these entries is reused.

    Files are done ``chunk_files`` at a time, a task per chunk on ``engine`` (:mod:`filtering.engine`; default:
    this process), each chunk saved under ``out_dir/parts/`` as it is finished, so an interrupted run goes on
    where it stopped; ``max_chunks_this_call`` stops after that many new chunks (returns None: call again). The
    arrays are then assembled chunk by chunk into memory-mapped ``.npy`` files: memory is bounded by a chunk
    (about 13 KB a file, most of it ORB key points), not by the number of files."""
    out_dir = Path(out_dir)
    engine = engine or EngineConfig()
    files = [entry["file_name"] for entry in entries]
    digest = hashlib.sha256(json.dumps([str(images_dir), files, ROTATIONS_DEG, QUARTER_TURNS, CENTRE_CROP, TIGHT_CROP,
                                        STATISTIC_NAMES, ORB_FEATURES, chunk_files,
                                        QUALITY_WEIGHTS]).encode()).hexdigest()[:16]
    existing = load_signals(out_dir, required=False)
    if existing is not None and existing[0]["signals_id"] == digest:
        return existing[0]
    unique = list(dict.fromkeys(files))
    parts = out_dir / "parts"
    parts.mkdir(parents=True, exist_ok=True)
    chunks = [unique[start:start + chunk_files] for start in range(0, len(unique), chunk_files)]
    todo = [number for number in range(len(chunks)) if not (parts / f"{digest}_{number:05d}.json").exists()]
    if max_chunks_this_call is not None and len(todo) > max_chunks_this_call:
        todo = todo[:max_chunks_this_call]
        stopped_early = True
    else:
        stopped_early = False
    with progress_bar(total=len(unique), initial=len(unique) - sum(len(chunks[n]) for n in todo), desc="signals",
                      unit="img", disable=not progress) as bar:
        def write_part(number: int, result: tuple[dict, list, list]) -> None:
            arrays, sha, failures = result
            with atomic_path(parts / f"{digest}_{number:05d}.npz") as tmp:
                with open(tmp, "wb") as handle:
                    np.savez(handle, **arrays)
            atomic_write_json(parts / f"{digest}_{number:05d}.json",
                              {"files": chunks[number], "sha256": sha, "failures": failures})  # marks it done
            if engine.address is not None:
                bar.update(len(chunks[number]))

        local_bar = bar if engine.address is None else None
        tasks = [(number, (str(images_dir), chunks[number], local_bar)) for number in todo]
        run_shards(engine.address, signals_of_files, tasks, write_part, "signals", engine.threads_per_worker)
    if stopped_early:
        return None
    return _assemble(out_dir, parts, digest, files, unique, chunks, chunk_files)


def _assemble(out_dir: Path, parts: Path, digest: str, files: list[str], unique: list[str],
              chunks: list[list[str]], chunk_files: int) -> dict:
    """The finished chunks as one ``.npy`` per array in manifest order, each written atomically through a memory
    map chunk by chunk (one array open at a time); then ``signals.json`` (removed first and written last: it marks
    the signals complete) and the parts are deleted."""
    position = {name: number for number, name in enumerate(unique)}
    file_of_row = np.array([position[name] for name in files], np.int64)
    order = np.argsort(file_of_row, kind="stable")  # rows grouped by file, so each chunk's rows are one range
    infos = [read_json_file(parts / f"{digest}_{number:05d}.json", "signals part") for number in range(len(chunks))]
    sha_of_file = [sha for info in infos for sha in info["sha256"]]
    failures = [failure for info in infos for failure in info["failures"]]
    # The record goes first and comes back last: while the arrays are replaced one by one there is none, so a kill
    # leaves no record over a mix of old and new arrays (the stage is then run again from its parts).
    (out_dir / SIGNALS_FILE).unlink(missing_ok=True)
    for key, empty in _empty_arrays(0).items():
        with atomic_path(out_dir / f"{key}.npy") as tmp:
            target = np.lib.format.open_memmap(tmp, mode="w+", dtype=empty.dtype, shape=(len(files), *empty.shape[1:]))
            for number, names in enumerate(chunks):
                start = number * chunk_files
                low, high = np.searchsorted(file_of_row[order], [start, start + len(names)])
                rows = order[low:high]
                with np.load(parts / f"{digest}_{number:05d}.npz") as part:
                    target[rows] = part[key][file_of_row[rows] - start]
            target.flush()
            del target
    record = {"signals_id": digest, "num_rows": len(files), "chunk_files": chunk_files,
              "rotations_deg": list(ROTATIONS_DEG), "quarter_turns": list(QUARTER_TURNS), "centre_crop": CENTRE_CROP, "tight_crop": TIGHT_CROP, "statistic_names": list(STATISTIC_NAMES),
              "sha256": [sha_of_file[position[name]] for name in files], "failures": failures}
    atomic_write_json(out_dir / SIGNALS_FILE, record)
    for path in parts.glob(f"{digest}_*"):
        path.unlink()  # the assembled arrays hold it all now
    return record


def load_signals(out_dir: str | os.PathLike, required: bool = True) -> tuple[dict, dict[str, np.ndarray]] | None:
    """``signals.json``'s record and the arrays (:data:`ARRAYS`, memory-mapped read-only: rows are read from disk
    as they are indexed); None when absent and not ``required``."""
    from filtering.config import read_stage_record

    out_dir = Path(out_dir)
    record = read_stage_record(out_dir / SIGNALS_FILE, "no image signals here; run the signals stage first", required)
    if record is None:
        return None
    return record, {key: np.load(out_dir / f"{key}.npy", mmap_mode="r") for key in ARRAYS}


_POPCOUNT = np.array([bin(i).count("1") for i in range(256)], np.uint8)


def hamming(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Bitwise Hamming distances between byte-packed hashes ``(..., B)`` (broadcast), as int32."""
    return _POPCOUNT[np.bitwise_xor(a, b)].sum(axis=-1, dtype=np.int32)


def tolerant_distance(signals: dict[str, np.ndarray], first: np.ndarray, second: np.ndarray,
                      name: str = "phash") -> np.ndarray:
    """Rotation- and crop-tolerant distance of row pairs by hash ``name`` (``phash`` or ``ink_phash``): the
    smallest Hamming distance between one image's hash and the other's hash or any of its variants (either way
    round)."""
    variants = signals["phash_variants" if name == "phash" else "ink_variants"]
    base_a, base_b = signals[name][first], signals[name][second]
    direct = hamming(base_a, base_b)
    a_to_b = hamming(variants[first], base_b[:, None, :]).min(axis=1)
    b_to_a = hamming(variants[second], base_a[:, None, :]).min(axis=1)
    return np.minimum(direct, np.minimum(a_to_b, b_to_a))


def ratio_matches(descriptors_a: np.ndarray, descriptors_b: np.ndarray,
                  ratio: float = 0.8) -> tuple[np.ndarray, np.ndarray]:
    """The ORB matches of ``descriptors_a`` ``(Ka, 32)`` into ``descriptors_b`` ``(Kb >= 2, 32)`` that pass Lowe's
    ratio test (nearest Hamming distance below ``ratio`` times the second nearest): the query rows, ascending, and
    their nearest train rows. The same matches as OpenCV's brute-force ``knnMatch(k=2)`` with the test (ties
    between the two nearest fail it either way, so which of them a matcher names first does not matter), at about
    half its CPU and without a Python object per match: faiss's flat binary index."""
    import faiss

    index = faiss.IndexBinaryFlat(descriptors_b.shape[1] * 8)
    index.add(np.ascontiguousarray(descriptors_b, np.uint8))
    distances, nearest = index.search(np.ascontiguousarray(descriptors_a, np.uint8), 2)
    good = np.flatnonzero(distances[:, 0] < ratio * distances[:, 1])
    return good, nearest[good, 0]


def verified_matches(signals: dict[str, np.ndarray], first: int, second: int, ratio: float = 0.8,
                     reprojection_px: float = 6.0) -> int:
    """How many ORB matches between two rows (Lowe's ratio test) agree with one RANSAC homography: high for two
    photos of one sheet whatever the rotation, crop, perspective or screen, low for different drawings; 0 when the
    homography is one no re-upload has (:func:`plausible_homography`)."""
    return verified_homography(signals, first, second, ratio, reprojection_px)[0]


def verified_homography(signals: dict[str, np.ndarray], first: int, second: int, ratio: float = 0.8,
                        reprojection_px: float = 6.0) -> tuple[int, np.ndarray | None]:
    """:func:`verified_matches` and the homography itself (``first``'s key points at :data:`ORB_LONG_SIDE_PX` to
    ``second``'s; None when there is none a re-upload can have)."""
    count_a, count_b = int(signals["orb_count"][first]), int(signals["orb_count"][second])
    if count_a < 8 or count_b < 8:
        return 0, None
    return homography_of(np.asarray(signals["orb_points"][first, :count_a]),
                         np.asarray(signals["orb_descriptors"][first, :count_a]),
                         np.asarray(signals["orb_points"][second, :count_b]),
                         np.asarray(signals["orb_descriptors"][second, :count_b]),
                         ransac_seed(first, second), ratio, reprojection_px)


def homography_of(points_a: np.ndarray, descriptors_a: np.ndarray, points_b: np.ndarray, descriptors_b: np.ndarray,
                  seed: int, ratio: float = 0.8, reprojection_px: float = 6.0) -> tuple[int, np.ndarray | None]:
    """:func:`verified_homography` on two images' key points (``(K, 2)``) and descriptors (at least 8 each), RANSAC
    seeded by ``seed`` (:func:`ransac_seed` of the two rows)."""
    query, train = ratio_matches(descriptors_a, descriptors_b, ratio)
    if len(query) < 8:
        return 0, None
    cv2.setRNGSeed(seed)  # RANSAC's samples: the same answer on every run
    homography, inliers = cv2.findHomography(points_a[query], points_b[train], cv2.RANSAC, reprojection_px)
    if homography is None or not plausible_homography(homography):
        return 0, None
    return int(inliers.sum()), homography / homography[2, 2]


def ransac_seed(first: int, second: int) -> int:
    """The seed of RANSAC for a pair of rows: fixed per pair, within OpenCV's (C int) range for any row."""
    return (int(first) * 1_000_003 + int(second)) % 2_147_483_647


def plausible_homography(homography: np.ndarray, max_scale: float = 4.0, max_perspective: float = 0.006) -> bool:
    """Whether a homography between two key-point sets (at :data:`ORB_LONG_SIDE_PX`) could be a re-upload: area
    scale within ``1 / max_scale`` .. ``max_scale``, not mirrored, and a perspective term a photo can have
    (``max_perspective`` per pixel). Matches between different drawings on similar paper fit degenerate ones."""
    homography = homography / homography[2, 2]
    area = float(np.linalg.det(homography[:2, :2]))
    return 1 / max_scale <= area <= max_scale and float(np.abs(homography[2, :2]).max()) <= max_perspective
