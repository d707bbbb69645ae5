"""COCO to and from Label Studio's JSON tasks and CVAT's XML ("CVAT for images 1.1"): box, mask, keypoints.

So a team can do the correction step in those tools. What maps to what:

- box: Label Studio ``rectanglelabels`` (percent of the image, as Label Studio stores them); CVAT ``<box>``
  (``xtl, ytl, xbr, ybr`` pixels).
- mask: a polygon segmentation becomes Label Studio ``polygonlabels`` / CVAT ``<polygon>`` (one per COCO
  polygon, vertices unchanged); an RLE segmentation becomes Label Studio ``brushlabels`` in Label Studio's own RLE
  (:func:`label_studio_rle_encode`, the "rle-pack" bit stream over the RGBA raster) / a CVAT ``<mask>`` (run lengths
  over the mask's box, row-major, background first). Both are exact: a polygon comes back as the same vertices, an
  RLE mask as the same pixels (written back as compressed COCO RLE).
- keypoints: Label Studio ``keypointlabels`` (one region per labelled joint; a hidden joint, visibility 1, carries
  ``meta.text = ["hidden"]``); CVAT ``<skeleton>`` of ``<points>`` (``occluded="1"`` for hidden, ``outside="1"``
  for unlabelled). The reader also takes one top-level ``<points>`` per joint, labelled with its name and joined to
  its figure by ``group_id`` (or, without one, to the image's only figure): the form datumaro writes, which has no
  skeletons.
- which regions make one figure: Label Studio ``parentID`` (the box's region id, ``a<annotation id>``); CVAT
  ``group_id`` (the annotation id).
- what neither tool models (image and annotation ids, ``area``, ``iscrowd``, extra keys such as ``attributes``
  and ``edits``, info, licenses, categories) travels in Label Studio task ``data.coco`` and in a CVAT
  ``<meta><coco>`` JSON element, and comes back unchanged. A file made in those tools without them still imports:
  ids are then numbered from 1 and ``area`` is the mask's pixel count.

Coordinates come back rounded to 6 decimals (Label Studio's percentages do not invert exactly in floating point).
"""

from __future__ import annotations

import json
import math
import os
import xml.etree.ElementTree as ElementTree
from pathlib import Path
from typing import Iterator

import numpy as np

from amateur_drawings.annotate.records import AnnotateError, mask_to_runs, runs_to_mask
from amateur_drawings.coco import CocoDataset
from amateur_drawings.coco.masks import mask_to_rle, polygons_to_mask, rle_to_mask
from amateur_drawings.coco.schema import CATEGORY_NAME, KEYPOINT_NAMES, SKELETON, category_dict
from amateur_drawings.errors import AnnotationError
from amateur_drawings.util.fileio import atomic_write_json, atomic_write_text
from amateur_drawings.safety.limits import check_image_size

DIGITS = 6
LS_RLE_SIZES = (3, 4, 8, 16)
SKELETON_LABEL = f"{CATEGORY_NAME} skeleton"
#: Annotation keys the two formats carry themselves; the rest travel in the ``coco`` side record.
_CARRIED = ("bbox", "segmentation", "keypoints")


def _number(value: float) -> int | float:
    value = round(float(value), DIGITS)
    return int(value) if value.is_integer() else value


# --- figures: the common middle of both formats --------------------------------------------------------------
def _figures(dataset: CocoDataset, image_id: int) -> Iterator[tuple[dict, dict]]:
    """``(annotation dict, figure)`` per annotation; figure = bbox, polygons or mask, keypoints ``(17, 3)``."""
    image = dataset.image(image_id)
    for row in dataset.annotation_rows(image_id):
        record = dataset.annotation_dict(int(row))
        segmentation = record.get("segmentation")
        figure = {"bbox": [float(v) for v in record["bbox"]], "polygons": None, "mask": None,
                  "keypoints": None if record.get("keypoints") is None
                  else np.asarray(record["keypoints"], float).reshape(-1, 3)}
        if isinstance(segmentation, dict):
            figure["mask"] = rle_to_mask(segmentation)
        elif segmentation:
            figure["polygons"] = [np.asarray(p, float) for p in segmentation]
        if figure["mask"] is not None and figure["mask"].shape != (image.height, image.width):
            raise AnnotateError(f"{dataset.source}: annotation {record['id']}: RLE size {figure['mask'].shape} is not "
                                f"the image's {image.height}x{image.width}")
        yield record, figure


def _side_record(dataset: CocoDataset) -> dict:
    return {"info": dataset.info, "licenses": dataset.licenses, "categories": dataset.categories}


def _annotation_side(record: dict) -> dict:
    side = {k: v for k, v in record.items() if k not in _CARRIED}
    side["has_keypoints"] = record.get("keypoints") is not None
    return side


#: What to do about the problems of the COCO data an import makes (it is checked before anything is written).
IMPORT_HINTS = {
    "labelstudio": "no COCO file was written; these records come from {source} (an image's file_name is its task's "
                   "data.coco.image, else read from data.image): correct them there (in Label Studio, or each task's "
                   "data.image), then import again",
    "cvat": "no COCO file was written; these records come from {source} (an image's file_name is its <image "
            "name=...>, or the <meta><coco> record's): correct them there, then import again",
}


def _rebuild(images: list[dict], figures: list[tuple[int, dict, dict | None]], side: dict | None,
             source: str, hint: str | None = None) -> CocoDataset:
    """A checked dataset from image records and ``(image id, figure, annotation side record)`` triples; its
    problems, when it has any, carry ``hint`` (what to correct where) instead of the CLI's `data validate` one."""
    annotations = []
    for _, _, annotation_side in figures:
        if annotation_side and "id" in annotation_side and (isinstance(annotation_side["id"], bool)
                                                            or not isinstance(annotation_side["id"], int)):
            raise AnnotateError(f"{source}: the coco side record's annotation id {annotation_side['id']!r} is not an "
                                f"integer")
    used_ids = {int(s["id"]) for _, _, s in figures if s and "id" in s}
    next_id = 1
    sizes = {}
    for number, image in enumerate(images):
        if not isinstance(image, dict):
            raise AnnotateError(f"{source}: image {number}: the coco side record is not an object")
        width, height = check_image_size(image.get("width"), image.get("height"), f"{source}: image {number}")
        if isinstance(image.get("id"), bool) or not isinstance(image.get("id"), int):
            raise AnnotateError(f"{source}: image {number}: id {str(image.get('id'))[:40]!r} is not an integer")
        sizes[image.get("id")] = (height, width)
    for image_id, figure, annotation_side in figures:
        height, width = sizes[image_id]
        record = dict(annotation_side or {})
        has_keypoints = record.pop("has_keypoints", figure["keypoints"] is not None)
        if "id" not in record:
            while next_id in used_ids:
                next_id += 1
            record["id"] = next_id
            used_ids.add(next_id)
        record.setdefault("image_id", image_id)
        record.setdefault("category_id", 1)
        record.setdefault("iscrowd", 0)
        record["bbox"] = [_number(v) for v in figure["bbox"]]
        if figure["mask"] is not None:  # the readers hand masks over as compressed RLE (one raster at a time)
            record["segmentation"] = figure["mask"] if isinstance(figure["mask"], dict) else mask_to_rle(figure["mask"])
            mask = rle_to_mask(record["segmentation"])
        else:
            polygons = [[_number(v) for v in p] for p in (figure["polygons"] or [])]
            record["segmentation"] = polygons
            mask = polygons_to_mask(polygons, height, width) if polygons else np.zeros((height, width), bool)
        record.setdefault("area", int(mask.sum()))
        if has_keypoints:
            keypoints = figure["keypoints"] if figure["keypoints"] is not None else np.zeros((len(KEYPOINT_NAMES), 3))
            record["keypoints"] = [_number(v) for v in np.asarray(keypoints).reshape(-1)]
            record.setdefault("num_keypoints", int((np.asarray(keypoints)[:, 2] > 0).sum()))
        annotations.append(record)
    coco = {"info": {}, "licenses": [], "categories": [category_dict()]}
    coco.update({k: v for k, v in (side or {}).items() if k in ("info", "licenses", "categories")})
    coco["images"], coco["annotations"] = images, annotations
    try:
        return CocoDataset.from_dict(coco, source=source)
    except AnnotationError as error:
        if not error.problems or hint is None:
            raise
        raise AnnotationError(str(error), error.problems, hint=hint) from None


# --- Label Studio's brush RLE ------------------------------------------------------------------------------
def label_studio_rle_encode(mask: np.ndarray) -> list[int]:
    """A bool ``(H, W)`` mask as Label Studio's brush ``rle`` (bytes as ints): the rle-pack bit stream (32-bit word
    count, 5-bit word size - 1, four 4-bit run-length sizes - 1, then runs) over the RGBA raster, every channel
    255 on the figure, 0 elsewhere, as Label Studio's own converter writes it."""
    flat = np.repeat(np.asarray(mask, dtype=bool).ravel(), 4)
    bits = [f"{flat.size:032b}", f"{8 - 1:05b}"] + [f"{size - 1:04b}" for size in LS_RLE_SIZES]
    if flat.size:
        change = np.flatnonzero(flat[1:] != flat[:-1]) + 1
        starts = np.concatenate([[0], change])
        lengths = np.diff(np.concatenate([starts, [flat.size]]))
        for start, length in zip(starts.tolist(), lengths.tolist()):
            word = "11111111" if flat[start] else "00000000"
            while length > 0:
                chunk = min(length, 1 << LS_RLE_SIZES[-1])
                length -= chunk
                if chunk == 1:  # a literal run of one word
                    bits.append("0" + "00" + "000" + word)
                    continue
                index = next(i for i, size in enumerate(LS_RLE_SIZES) if chunk - 1 < (1 << size))
                bits.append("1" + f"{index:02b}" + format(chunk - 1, f"0{LS_RLE_SIZES[index]}b") + word)
    stream = "".join(bits)
    stream += "0" * (-len(stream) % 8)
    return list(int(stream, 2).to_bytes(len(stream) // 8, "big")) if stream else []


def label_studio_rle_decode(rle: list[int], height: int, width: int, where: str = "rle") -> np.ndarray:
    """Inverse of :func:`label_studio_rle_encode` for any rle-pack stream (literal and repeated runs); the figure is
    where the alpha channel is non-zero, as Label Studio's converter reads it."""
    try:
        bits = np.unpackbits(np.asarray(rle, dtype=np.uint8))
    except (TypeError, ValueError, OverflowError) as error:
        raise AnnotateError(f"{where}: brush rle must be a list of bytes: {error}") from None
    position = 0

    def read(count: int) -> int:
        nonlocal position
        if position + count > bits.size:
            raise AnnotateError(f"{where}: brush rle ends early")
        value = 0
        for bit in bits[position:position + count].tolist():
            value = (value << 1) | bit
        position += count
        return value

    total = read(32)
    word_size = read(5) + 1
    sizes = [read(4) + 1 for _ in range(4)]
    check_image_size(width, height, where, "brush mask")
    if total != height * width * 4:
        raise AnnotateError(f"{where}: brush rle holds {total} values, a {width}x{height} RGBA image has "
                            f"{height * width * 4}")
    alpha = np.zeros(height * width, dtype=bool)  # value k of the RGBA raster is alpha when k % 4 == 3
    index = 0
    while index < total:
        repeated = read(1)
        end = index + 1 + read(sizes[read(2)])
        if end > total:
            raise AnnotateError(f"{where}: brush rle runs past the image")
        if repeated:
            if read(word_size):
                alpha[index // 4:end // 4] = True  # the alphas k = 4p + 3 in [index, end)
        else:
            for k in range(index, end):
                if read(word_size) and k % 4 == 3:
                    alpha[k // 4] = True
        index = end
    return alpha.reshape(height, width)


# --- Label Studio --------------------------------------------------------------------------------------------
def to_label_studio(dataset: CocoDataset, image_url_prefix: str = "") -> list[dict]:
    """One Label Studio task per image (``data.image`` = ``image_url_prefix + file_name``), its figures as one
    annotation's results; the labelling config is :data:`LABEL_STUDIO_CONFIG`."""
    tasks = []
    for image in dataset.iter_images():
        width, height = image.width, image.height
        results, sides = [], {}
        for record, figure in _figures(dataset, image.id):
            region = f"a{record['id']}"
            sides[str(record["id"])] = _annotation_side(record)
            common = {"to_name": "image", "original_width": width, "original_height": height, "image_rotation": 0}
            x, y, w, h = figure["bbox"]
            results.append({"id": region, "type": "rectanglelabels", "from_name": "bbox", **common,
                            "value": {"x": 100 * x / width, "y": 100 * y / height, "width": 100 * w / width,
                                      "height": 100 * h / height, "rotation": 0,
                                      "rectanglelabels": [CATEGORY_NAME]}})
            for k, polygon in enumerate(figure["polygons"] or []):
                points = polygon.reshape(-1, 2)
                results.append({"id": f"{region}_p{k}", "parentID": region, "type": "polygonlabels",
                                "from_name": "polygon", **common,
                                "value": {"points": [[100 * px / width, 100 * py / height] for px, py in points],
                                          "closed": True, "polygonlabels": [CATEGORY_NAME]}})
            if figure["mask"] is not None:
                results.append({"id": f"{region}_m", "parentID": region, "type": "brushlabels", "from_name": "mask",
                                **common, "value": {"format": "rle", "rle": label_studio_rle_encode(figure["mask"]),
                                                    "brushlabels": [CATEGORY_NAME]}})
            if figure["keypoints"] is not None:
                for k, (px, py, v) in enumerate(figure["keypoints"]):
                    if v <= 0:
                        continue
                    result = {"id": f"{region}_k{k}", "parentID": region, "type": "keypointlabels",
                              "from_name": "keypoints", **common,
                              "value": {"x": 100 * px / width, "y": 100 * py / height, "width": 0.5,
                                        "keypointlabels": [KEYPOINT_NAMES[k]]}}
                    if v == 1:
                        result["meta"] = {"text": ["hidden"]}
                    results.append(result)
        tasks.append({"id": image.id,
                      "data": {"image": image_url_prefix + image.file_name,
                               "coco": {"image": dataset.image_dict(dataset.image_row(image.id)),
                                        "annotations": sides, **_side_record(dataset)}},
                      "annotations": [{"result": results}]})
    return tasks


#: The Label Studio labelling config the exported tasks fit (paste it into the project's settings).
LABEL_STUDIO_CONFIG = (
    '<View>\n  <Image name="image" value="$image" zoom="true"/>\n'
    f'  <RectangleLabels name="bbox" toName="image"><Label value="{CATEGORY_NAME}"/></RectangleLabels>\n'
    f'  <PolygonLabels name="polygon" toName="image"><Label value="{CATEGORY_NAME}"/></PolygonLabels>\n'
    f'  <BrushLabels name="mask" toName="image"><Label value="{CATEGORY_NAME}"/></BrushLabels>\n'
    '  <KeyPointLabels name="keypoints" toName="image">'
    # model_index: the keypoint order of Label Studio's own COCO export, which refuses a config without it
    + "".join(f'<Label value="{name}" model_index="{k}"/>' for k, name in enumerate(KEYPOINT_NAMES))
    + "</KeyPointLabels>\n</View>\n"
)


def write_label_studio(dataset: CocoDataset, path: str | os.PathLike, image_url_prefix: str = "") -> Path:
    """Write the tasks as a JSON list (Label Studio's import format) and the labelling config beside it."""
    path = Path(path)
    atomic_write_json(path, to_label_studio(dataset, image_url_prefix))
    atomic_write_text(path.with_suffix(".label_config.xml"), LABEL_STUDIO_CONFIG)
    return path


#: Label Studio's own addresses of an image: a local file below its document root, and an uploaded file.
LOCAL_FILES_MARKER, UPLOAD_MARKER = "/data/local-files/?d=", "/data/upload/"


def _image_url(task: dict, where: str) -> str:
    image = _mapping(task.get("data"), f"{where}: data").get("image")
    if not isinstance(image, str) or not image:
        raise AnnotateError(f"{where}: data.image is missing")
    return image


def label_studio_image_names(urls: list[str]) -> list[str]:
    """COCO ``file_name`` values for the images of tasks that carry no ``data.coco`` record, from their
    ``data.image``: a local file (``/data/local-files/?d=PATH``) is PATH, relative to Label Studio's document root;
    an upload (``/data/upload/PROJECT/NAME``) is ``PROJECT/NAME`` (Label Studio's stored name); a relative path is
    kept whole; the path of any other address (``http(s)://``, ``s3://``, ``gs://``, an absolute path) keeps the
    fewest trailing folders that tell every task's image apart, so ``.../char1/texture.png`` and
    ``.../char2/texture.png`` stay ``char1/texture.png`` and ``char2/texture.png``, not ``texture.png`` twice."""
    from urllib.parse import unquote, urlsplit

    names: list[str | None] = []
    parts: dict[int, list[str]] = {}
    for index, url in enumerate(urls):
        if LOCAL_FILES_MARKER in url or url.startswith("?d="):
            query = url.split("?", 1)[1]
            value = next((item[2:] for item in query.split("&") if item.startswith("d=")), "")
            names.append(unquote(value).lstrip("/"))
        elif UPLOAD_MARKER in url:
            names.append(unquote(url.split(UPLOAD_MARKER, 1)[1].split("?", 1)[0]))
        elif "://" in url or url.startswith("/"):
            parts[index] = [part for part in unquote(urlsplit(url).path).split("/") if part]
            names.append(None)
        else:
            names.append(unquote(url))
    # One depth for all (the images keep one common root); the same address twice stays one name (the checks
    # then name the duplicate) and does not lengthen the others.
    distinct = {tuple(path) for path in parts.values()}
    kept = {name for name in names if name is not None}
    depth = 1
    while True:
        trimmed_distinct = {"/".join(path[-depth:]) for path in distinct}
        if (len(trimmed_distinct) == len(distinct) and not trimmed_distinct & kept) or \
                all(depth >= len(path) for path in distinct):
            break
        depth += 1
    trimmed = {index: "/".join(path[-depth:]) for index, path in parts.items()}
    return [name if name is not None else trimmed[index] for index, name in enumerate(names)]


def _compress_masks(figures) -> None:
    """Each figure's raster mask as compressed RLE, once its image is read: a file of many images then holds one
    image's rasters at a time, not every figure's."""
    for figure in figures:
        if isinstance(figure["mask"], np.ndarray):
            figure["mask"] = mask_to_rle(figure["mask"])


def _mapping(value: object, where: str) -> dict:
    """``value`` when it is a JSON object, ``{}`` when it is missing (null); else :class:`AnnotateError`."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise AnnotateError(f"{where}: expected an object, got {type(value).__name__}")
    return value


def _sequence(value: object, where: str) -> list:
    if value is None:
        return []
    if not isinstance(value, list):
        raise AnnotateError(f"{where}: expected a list, got {type(value).__name__}")
    return value


def _finite(value: object, where: str) -> float:
    try:
        number = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan
    except OverflowError:  # an integer beyond any double
        number = math.nan
    if not math.isfinite(number):
        raise AnnotateError(f"{where}: expected a finite number, got {str(value)[:60]!r}")
    return number


def _inside(x: float, y: float, width: int, height: int, where: str, tolerance: float = 1.0) -> None:
    """Out-of-frame geometry is refused, never moved (``tolerance`` px of rounding allowed)."""
    if not (-tolerance <= x <= width + tolerance and -tolerance <= y <= height + tolerance):
        raise AnnotateError(f"{where}: ({x:g}, {y:g}) is outside the {width}x{height} image")


def from_label_studio(tasks: object, source: str = "<label studio>") -> CocoDataset:
    """A checked dataset from Label Studio tasks (a JSON list, as Label Studio exports them)."""
    if not isinstance(tasks, list):
        raise AnnotateError(f"{source}: expected a JSON list of Label Studio tasks")
    images, figures, side = [], [], None
    named_from_url: list[int] = []  # images without a data.coco record: named from data.image, all at once
    for number, task in enumerate(tasks):
        where = f"{source}: task {number}"
        if not isinstance(task, dict):
            raise AnnotateError(f"{where}: not a task object")
        data = _mapping(task.get("data"), f"{where}: data")
        coco = _mapping(data.get("coco"), f"{where}: data.coco")
        side = side or ({k: coco[k] for k in ("info", "licenses", "categories") if k in coco} or None)
        entries = _sequence(task.get("annotations") or task.get("completions"), f"{where}: annotations")
        results = []
        if entries:
            entry = _mapping(entries[-1], f"{where}: annotations[{len(entries) - 1}]")
            results = _sequence(entry.get("result"), f"{where}: annotations[{len(entries) - 1}].result")
        for k, result in enumerate(results):
            if not isinstance(result, dict):
                raise AnnotateError(f"{where}: result {k}: expected an object, got {type(result).__name__}")
        sizes = [(r.get("original_width"), r.get("original_height")) for r in results if r.get("original_width")]
        image = dict(_mapping(coco.get("image"), f"{where}: data.coco.image"))
        if not image:
            if not sizes:
                raise AnnotateError(f"{where}: no image size (no coco record and no result with original_width)")
            task_id = task.get("id")
            if task_id is not None and (isinstance(task_id, bool) or not isinstance(task_id, int)):
                raise AnnotateError(f"{where}: id must be an integer, got {task_id!r}")
            width, height = check_image_size(sizes[0][0], sizes[0][1], f"{where}: original_width/original_height")
            image = {"id": task_id or number + 1, "file_name": _image_url(task, where), "width": width,
                     "height": height}
            named_from_url.append(len(images))
        images.append(image)
        width, height = check_image_size(image.get("width"), image.get("height"), f"{where}: image")
        regions: dict[str, dict] = {}
        order: list[str] = []
        for result in results:
            if result.get("type") != "rectanglelabels":
                continue
            value = _mapping(result.get("value"), f"{where}: region {result.get('id')!r}: value")
            x, y, w, h = (_finite(value.get(key), f"{where}: region {result.get('id')!r}: value.{key}")
                          for key in ("x", "y", "width", "height"))
            if not isinstance(result.get("id"), str):
                raise AnnotateError(f"{where}: a rectanglelabels region needs a string id, got {result.get('id')!r}")
            regions[result["id"]] = {"bbox": [x * width / 100, y * height / 100, w * width / 100, h * height / 100],
                                     "polygons": None, "mask": None, "keypoints": None}
            order.append(result["id"])
        for result in results:
            kind = result.get("type")
            if kind == "rectanglelabels" or kind not in ("polygonlabels", "brushlabels", "keypointlabels"):
                continue
            region_where = f"{where}: region {str(result.get('id'))[:40]!r} ({kind})"
            parent = result.get("parentID") or (order[0] if len(order) == 1 else None)
            if not isinstance(parent, str) or parent not in regions:
                raise AnnotateError(f"{region_where} belongs to no box: give it a parentID naming its figure's "
                                    f"rectangle")
            figure, value = regions[parent], _mapping(result.get("value"), f"{region_where}: value")
            if kind == "polygonlabels":
                points = _sequence(value.get("points"), f"{region_where}: value.points")
                if not all(isinstance(p, list) and len(p) == 2 for p in points):
                    raise AnnotateError(f"{region_where}: value.points must be a list of [x, y] percentages")
                xy = np.asarray([[_finite(v, f"{region_where}: value.points") for v in p] for p in points], float)
                xy = xy.reshape(-1, 2) * (width / 100, height / 100)
                figure["polygons"] = (figure["polygons"] or []) + [xy.reshape(-1)]
            elif kind == "brushlabels":
                mask = label_studio_rle_decode(value.get("rle"), height, width, f"{region_where}: value.rle")
                figure["mask"] = mask if figure["mask"] is None else figure["mask"] | mask
            else:
                names = _sequence(value.get("keypointlabels"), f"{region_where}: value.keypointlabels")
                name = names[0] if names else ""
                if name not in KEYPOINT_NAMES:
                    raise AnnotateError(f"{region_where}: keypoint label {str(name)[:40]!r} is not one of "
                                        f"{', '.join(KEYPOINT_NAMES)}")
                if figure["keypoints"] is None:
                    figure["keypoints"] = np.zeros((len(KEYPOINT_NAMES), 3))
                meta = _mapping(result.get("meta"), f"{region_where}: meta")
                hidden = "hidden" in _sequence(meta.get("text"), f"{region_where}: meta.text")
                x = _finite(value.get("x"), f"{region_where}: value.x") * width / 100
                y = _finite(value.get("y"), f"{region_where}: value.y") * height / 100
                _inside(x, y, width, height, f"{region_where}: keypoint {name}")
                figure["keypoints"][KEYPOINT_NAMES.index(name)] = (x, y, 1 if hidden else 2)
        annotation_sides = _mapping(coco.get("annotations"), f"{where}: data.coco.annotations")
        _compress_masks(regions.values())
        for region in order:
            annotation_side = annotation_sides.get(region[1:]) if region.startswith("a") else None
            figures.append((image.get("id"), regions[region], _mapping(annotation_side, f"{where}: data.coco."
                                                                                          f"annotations[{region[1:]}]")
                            or None))
    names = label_studio_image_names([images[index]["file_name"] for index in named_from_url])
    for index, name in zip(named_from_url, names):
        images[index]["file_name"] = name
    return _rebuild(images, figures, side, source, IMPORT_HINTS["labelstudio"].format(source=source))


def read_label_studio(path: str | os.PathLike) -> CocoDataset:
    path = Path(path)
    try:
        tasks = json.loads(path.read_text(encoding="utf-8"))
    except RecursionError:
        raise AnnotateError(f"{path}: cannot read Label Studio JSON: values nested too deeply") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise AnnotateError(f"{path}: cannot read Label Studio JSON: {error}") from None
    return from_label_studio(tasks, str(path))


# --- CVAT for images 1.1 -------------------------------------------------------------------------------------
def _fmt(value: float) -> str:
    return repr(_number(value))


def _cvat_mask_rle(mask: np.ndarray) -> tuple[str, int, int, int, int]:
    """CVAT's mask: run lengths (background first) over the mask's box, row-major, and that box's left, top,
    width, height."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return "", 0, 0, 0, 0
    top, left = int(rows[0]), int(cols[0])
    runs = mask_to_runs(mask[top:rows[-1] + 1, left:cols[-1] + 1])
    return ", ".join(map(str, runs)), left, top, int(cols[-1] + 1 - left), int(rows[-1] + 1 - top)


def to_cvat_xml(dataset: CocoDataset) -> str:
    """The dataset as a CVAT for images 1.1 XML document."""
    root = ElementTree.Element("annotations")
    ElementTree.SubElement(root, "version").text = "1.1"
    meta = ElementTree.SubElement(root, "meta")
    labels = ElementTree.SubElement(ElementTree.SubElement(meta, "task"), "labels")
    figure_label = ElementTree.SubElement(labels, "label")
    ElementTree.SubElement(figure_label, "name").text = CATEGORY_NAME
    ElementTree.SubElement(figure_label, "type").text = "any"
    skeleton = ElementTree.SubElement(labels, "label")
    ElementTree.SubElement(skeleton, "name").text = SKELETON_LABEL
    ElementTree.SubElement(skeleton, "type").text = "skeleton"
    ElementTree.SubElement(skeleton, "svg").text = "".join(
        f'<line x1="0" y1="0" x2="0" y2="0" data-type="edge" data-node-from="{a + 1}" data-node-to="{b + 1}"></line>'
        for a, b in SKELETON) + "".join(
        f'<circle r="0.75" cx="{(k % 5) * 20 + 10}" cy="{(k // 5) * 20 + 10}" data-type="element node" '
        f'data-element-id="{k + 1}" data-node-id="{k + 1}" data-label-name="{name}"></circle>'
        for k, name in enumerate(KEYPOINT_NAMES))
    for name in KEYPOINT_NAMES:
        point = ElementTree.SubElement(labels, "label")
        ElementTree.SubElement(point, "name").text = name
        ElementTree.SubElement(point, "type").text = "points"
        ElementTree.SubElement(point, "parent").text = SKELETON_LABEL
    side = {**_side_record(dataset), "images": [], "annotations": {}}
    for frame, image in enumerate(dataset.iter_images()):
        side["images"].append(dataset.image_dict(dataset.image_row(image.id)))
        element = ElementTree.SubElement(root, "image", id=str(frame), name=image.file_name, width=str(image.width),
                                         height=str(image.height))
        for record, figure in _figures(dataset, image.id):
            side["annotations"][str(record["id"])] = _annotation_side(record)
            common = {"label": CATEGORY_NAME, "source": "manual", "occluded": "0", "z_order": "0",
                      "group_id": str(record["id"])}
            x, y, w, h = figure["bbox"]
            ElementTree.SubElement(element, "box", **common, xtl=_fmt(x), ytl=_fmt(y), xbr=_fmt(x + w),
                                   ybr=_fmt(y + h))
            for polygon in figure["polygons"] or []:
                points = ";".join(f"{_fmt(px)},{_fmt(py)}" for px, py in polygon.reshape(-1, 2))
                ElementTree.SubElement(element, "polygon", **common, points=points)
            if figure["mask"] is not None:
                rle, left, top, mask_width, mask_height = _cvat_mask_rle(figure["mask"])
                ElementTree.SubElement(element, "mask", **common, rle=rle, left=str(left), top=str(top),
                                       width=str(mask_width), height=str(mask_height))
            if figure["keypoints"] is not None:
                group = ElementTree.SubElement(element, "skeleton", label=SKELETON_LABEL, source="manual",
                                               z_order="0", group_id=str(record["id"]))
                for k, (px, py, v) in enumerate(figure["keypoints"]):
                    ElementTree.SubElement(group, "points", label=KEYPOINT_NAMES[k], source="manual",
                                           outside="1" if v <= 0 else "0", occluded="1" if v == 1 else "0",
                                           points=f"{_fmt(px)},{_fmt(py)}")
    ElementTree.SubElement(meta, "coco").text = json.dumps(side, ensure_ascii=False, allow_nan=False)
    ElementTree.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ElementTree.tostring(root, encoding="unicode") + "\n"


def write_cvat(dataset: CocoDataset, path: str | os.PathLike) -> Path:
    return atomic_write_text(path, to_cvat_xml(dataset))


def _points(text: str | None, where: str) -> np.ndarray:
    try:
        pairs = [[float(v) for v in pair.split(",")] for pair in (text or "").split(";") if pair.strip()]
    except ValueError:
        pairs = None
    if pairs is None or not all(len(pair) == 2 for pair in pairs) or not np.isfinite(pairs).all():
        raise AnnotateError(f"{where}: points must be finite 'x,y;x,y;...', got {str(text)[:60]!r}")
    return np.asarray(pairs, dtype=np.float64).reshape(-1, 2)


def _attribute(child, key: str, where: str, kind: type = float) -> float:
    """A numeric attribute of a CVAT element: present, a number, finite (``kind=int``: a whole number)."""
    text = child.get(key)
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise AnnotateError(f"{where}: attribute {key} must be a number, got {text!r}") from None
    if not np.isfinite(value) or (kind is int and not value.is_integer()):
        raise AnnotateError(f"{where}: attribute {key} must be a finite {'whole ' if kind is int else ''}number, "
                            f"got {text!r}")
    return int(value) if kind is int else value


def _cvat_side(root, source: str) -> tuple[dict | None, list, dict]:
    side_text = root.findtext("meta/coco")
    if not side_text:
        return None, [], {}
    try:
        side = json.loads(side_text)
    except (json.JSONDecodeError, RecursionError) as error:
        raise AnnotateError(f"{source}: meta/coco is not JSON: {str(error)[:120]}") from None
    side = _mapping(side, f"{source}: meta/coco")
    images = _sequence(side.get("images"), f"{source}: meta/coco.images")
    for number, image in enumerate(images):
        _mapping(image, f"{source}: meta/coco.images[{number}]")
    return side, images, _mapping(side.get("annotations"), f"{source}: meta/coco.annotations")


def _joint(point: ElementTree.Element, keypoints: np.ndarray, width: int, height: int, where: str) -> None:
    """One ``<points>`` labelled with a joint's name into ``keypoints`` (17, 3): ``outside="1"`` leaves it unlabelled
    (v = 0), ``occluded="1"`` is hidden (v = 1), else visible (v = 2)."""
    name = point.get("label")
    if name not in KEYPOINT_NAMES:
        raise AnnotateError(f"{where}: point label {str(name)[:40]!r} is not a COCO keypoint")
    if point.get("outside") == "1":
        return
    xy = _points(point.get("points"), where)
    if xy.shape != (1, 2):
        raise AnnotateError(f"{where}: point {name}: points must be one 'x,y' pair")
    x, y = xy[0]
    _inside(x, y, width, height, f"{where}: point {name}")
    keypoints[KEYPOINT_NAMES.index(name)] = (x, y, 1 if point.get("occluded") == "1" else 2)


def from_cvat_xml(text: str, source: str = "<cvat>") -> CocoDataset:
    """A checked dataset from a CVAT for images 1.1 XML document."""
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as error:
        raise AnnotateError(f"{source}: not CVAT XML: {error}") from None
    if root.tag != "annotations":
        raise AnnotateError(f"{source}: not CVAT XML (root element <{root.tag}>, expected <annotations>)")
    side, side_images, side_annotations = _cvat_side(root, source)
    images, figures = [], []
    for frame, element in enumerate(root.iter("image")):
        where = f"{source}: image {element.get('name')!r}"
        try:
            width, height = (_attribute(element, key, where, int) for key in ("width", "height"))
        except AnnotateError:
            raise AnnotateError(f"{where}: width and height must be integers, got {element.get('width')!r}, "
                                f"{element.get('height')!r}") from None
        width, height = check_image_size(width, height, where)
        image = dict(side_images[frame]) if frame < len(side_images) else {
            "id": frame + 1, "file_name": element.get("name"), "width": width, "height": height}
        images.append(image)
        groups: dict[str, dict] = {}
        order: list[str] = []
        loose_points: list[tuple[ElementTree.Element, str]] = []

        def group(child) -> dict:
            key = child.get("group_id") or f"shape{len(order)}"
            if key not in groups:
                groups[key] = {"bbox": None, "polygons": None, "mask": None, "keypoints": None}
                order.append(key)
            return groups[key]

        for child in element:
            shape_where = f"{where}: <{child.tag}> group {child.get('group_id')}"
            if child.tag == "box":
                x0, y0, x1, y1 = (_attribute(child, k, shape_where) for k in ("xtl", "ytl", "xbr", "ybr"))
                group(child)["bbox"] = [x0, y0, x1 - x0, y1 - y0]
            elif child.tag == "polygon":
                figure = group(child)
                figure["polygons"] = (figure["polygons"] or []) + [_points(child.get("points"), shape_where).ravel()]
            elif child.tag == "mask":
                left, top, mask_width, mask_height = (_attribute(child, k, shape_where, int)
                                                      for k in ("left", "top", "width", "height"))
                if min(left, top, mask_width, mask_height) < 0 or left + mask_width > width \
                        or top + mask_height > height:
                    raise AnnotateError(f"{shape_where}: the mask's box (left {left}, top {top}, {mask_width}x"
                                        f"{mask_height}) leaves the {width}x{height} image")
                try:
                    runs = [int(v) for v in (child.get("rle") or "").replace(" ", "").split(",") if v]
                except ValueError:
                    raise AnnotateError(f"{shape_where}: rle must be comma-separated integers") from None
                mask = np.zeros((height, width), dtype=bool)
                if mask_width and mask_height:
                    crop = runs_to_mask(runs, mask_height, mask_width, f"{shape_where}: rle")
                    mask[top:top + mask_height, left:left + mask_width] = crop
                elif any(runs):
                    raise AnnotateError(f"{shape_where}: rle has pixels but the mask's box is empty")
                figure = group(child)
                figure["mask"] = mask if figure["mask"] is None else figure["mask"] | mask
            elif child.tag == "skeleton":
                keypoints = np.zeros((len(KEYPOINT_NAMES), 3))
                for point in child.iter("points"):
                    _joint(point, keypoints, width, height, shape_where)
                group(child)["keypoints"] = keypoints
            elif child.tag == "points":  # one shape per joint, as CVAT's and datumaro's files without skeletons
                loose_points.append((child, shape_where))
        for child, shape_where in loose_points:
            key = child.get("group_id")
            if key is None:  # no group: the image's one figure
                if len(order) != 1:
                    raise AnnotateError(f"{shape_where}: a <points> without group_id on an image of {len(order)} "
                                        f"figures: give it the group_id of its figure's <box>")
                key = order[0]
            if key not in groups:
                raise AnnotateError(f"{shape_where}: no <box> has group_id {key}")
            if groups[key]["keypoints"] is None:
                groups[key]["keypoints"] = np.zeros((len(KEYPOINT_NAMES), 3))
            _joint(child, groups[key]["keypoints"], width, height, shape_where)
        _compress_masks(groups.values())
        for key in order:
            figure = groups[key]
            if figure["bbox"] is None:
                raise AnnotateError(f"{where}: group {key} has no <box>: every figure needs one")
            figures.append((image.get("id"), figure, _mapping(side_annotations.get(key),
                                                               f"{source}: meta/coco.annotations[{key}]") or None))
    return _rebuild(images, figures, side, source, IMPORT_HINTS["cvat"].format(source=source))


def read_cvat(path: str | os.PathLike) -> CocoDataset:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise AnnotateError(f"{path}: cannot read CVAT XML: {error}") from None
    return from_cvat_xml(text, str(path))
