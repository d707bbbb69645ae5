"""COCO to and from Label Studio's JSON tasks: box (``rectanglelabels``), mask (``polygonlabels`` or
``brushlabels`` in Label Studio's own RLE), keypoints (``keypointlabels``), one figure's regions joined by
``parentID``; what Label Studio does not model travels in each task's ``data.coco``. The mapping, shared with CVAT:
:mod:`~amateur_drawings.annotate.interchange`.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from amateur_drawings.annotate.interchange import (annotation_side_record, as_mapping, as_sequence, check_inside,
                                                  coco_figures, compress_masks, finite_number, rebuild_dataset,
                                                  side_record)
from amateur_drawings.annotate.records import AnnotateError
from amateur_drawings.coco import CocoDataset
from amateur_drawings.coco.schema import CATEGORY_NAME, KEYPOINT_NAMES
from amateur_drawings.safety.limits import check_image_size
from amateur_drawings.util.fileio import atomic_write_json, atomic_write_text, read_json_file

LS_RLE_SIZES = (3, 4, 8, 16)
#: What to do about the problems of the COCO data an import makes (it is checked before anything is written).
IMPORT_HINT = ("no COCO file was written; these records come from {source} (an image's file_name is its task's "
               "data.coco.image, else read from data.image): correct them there (in Label Studio, or each task's "
               "data.image), then import again")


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
        for record, figure in coco_figures(dataset, image.id):
            region = f"a{record['id']}"
            sides[str(record["id"])] = annotation_side_record(record)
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
                                        "annotations": sides, **side_record(dataset)}},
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
    image = as_mapping(task.get("data"), f"{where}: data").get("image")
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
        data = as_mapping(task.get("data"), f"{where}: data")
        coco = as_mapping(data.get("coco"), f"{where}: data.coco")
        side = side or ({k: coco[k] for k in ("info", "licenses", "categories") if k in coco} or None)
        entries = as_sequence(task.get("annotations") or task.get("completions"), f"{where}: annotations")
        results = []
        if entries:
            entry = as_mapping(entries[-1], f"{where}: annotations[{len(entries) - 1}]")
            results = as_sequence(entry.get("result"), f"{where}: annotations[{len(entries) - 1}].result")
        for k, result in enumerate(results):
            if not isinstance(result, dict):
                raise AnnotateError(f"{where}: result {k}: expected an object, got {type(result).__name__}")
        sizes = [(r.get("original_width"), r.get("original_height")) for r in results if r.get("original_width")]
        image = dict(as_mapping(coco.get("image"), f"{where}: data.coco.image"))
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
            value = as_mapping(result.get("value"), f"{where}: region {result.get('id')!r}: value")
            x, y, w, h = (finite_number(value.get(key), f"{where}: region {result.get('id')!r}: value.{key}")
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
            figure, value = regions[parent], as_mapping(result.get("value"), f"{region_where}: value")
            if kind == "polygonlabels":
                points = as_sequence(value.get("points"), f"{region_where}: value.points")
                if not all(isinstance(p, list) and len(p) == 2 for p in points):
                    raise AnnotateError(f"{region_where}: value.points must be a list of [x, y] percentages")
                xy = np.asarray([[finite_number(v, f"{region_where}: value.points") for v in p] for p in points], float)
                xy = xy.reshape(-1, 2) * (width / 100, height / 100)
                figure["polygons"] = (figure["polygons"] or []) + [xy.reshape(-1)]
            elif kind == "brushlabels":
                mask = label_studio_rle_decode(value.get("rle"), height, width, f"{region_where}: value.rle")
                figure["mask"] = mask if figure["mask"] is None else figure["mask"] | mask
            else:
                names = as_sequence(value.get("keypointlabels"), f"{region_where}: value.keypointlabels")
                name = names[0] if names else ""
                if name not in KEYPOINT_NAMES:
                    raise AnnotateError(f"{region_where}: keypoint label {str(name)[:40]!r} is not one of "
                                        f"{', '.join(KEYPOINT_NAMES)}")
                if figure["keypoints"] is None:
                    figure["keypoints"] = np.zeros((len(KEYPOINT_NAMES), 3))
                meta = as_mapping(result.get("meta"), f"{region_where}: meta")
                hidden = "hidden" in as_sequence(meta.get("text"), f"{region_where}: meta.text")
                x = finite_number(value.get("x"), f"{region_where}: value.x") * width / 100
                y = finite_number(value.get("y"), f"{region_where}: value.y") * height / 100
                check_inside(x, y, width, height, f"{region_where}: keypoint {name}")
                figure["keypoints"][KEYPOINT_NAMES.index(name)] = (x, y, 1 if hidden else 2)
        annotation_sides = as_mapping(coco.get("annotations"), f"{where}: data.coco.annotations")
        compress_masks(regions.values())
        for region in order:
            annotation_side = annotation_sides.get(region[1:]) if region.startswith("a") else None
            figures.append((image.get("id"), regions[region], as_mapping(annotation_side, f"{where}: data.coco."
                                                                                          f"annotations[{region[1:]}]")
                            or None))
    names = label_studio_image_names([images[index]["file_name"] for index in named_from_url])
    for index, name in zip(named_from_url, names):
        images[index]["file_name"] = name
    return rebuild_dataset(images, figures, side, source, IMPORT_HINT.format(source=source))


def read_label_studio(path: str | os.PathLike) -> CocoDataset:
    path = Path(path)
    return from_label_studio(read_json_file(path, "Label Studio JSON", AnnotateError), str(path))
