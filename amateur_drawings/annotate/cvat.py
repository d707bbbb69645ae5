"""COCO to and from CVAT's XML ("CVAT for images 1.1"): ``<box>``, ``<polygon>`` or ``<mask>`` (run lengths over
the mask's box), a ``<skeleton>`` of ``<points>`` (or datumaro's one ``<points>`` per joint), one figure's shapes joined
by ``group_id``; what CVAT does not model travels in a ``<meta><coco>`` JSON element. The mapping, shared with
Label Studio: :mod:`~amateur_drawings.annotate.interchange`.
"""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np

from amateur_drawings.annotate.interchange import (annotation_side_record, as_mapping, as_sequence, check_inside,
                                                  coco_figures, compress_masks, rebuild_dataset, rounded, side_record)
from amateur_drawings.annotate.records import AnnotateError, mask_to_runs, runs_to_mask
from amateur_drawings.coco import CocoDataset
from amateur_drawings.coco.schema import CATEGORY_NAME, KEYPOINT_NAMES, SKELETON
from amateur_drawings.safety.limits import check_image_size
from amateur_drawings.util.fileio import atomic_write_text, read_bounded_text

SKELETON_LABEL = f"{CATEGORY_NAME} skeleton"
#: What to do about the problems of the COCO data an import makes (it is checked before anything is written).
IMPORT_HINT = ("no COCO file was written; these records come from {source} (an image's file_name is its <image "
               "name=...>, or the <meta><coco> record's): correct them there, then import again")


def _fmt(value: float) -> str:
    return repr(rounded(value))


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
    side = {**side_record(dataset), "images": [], "annotations": {}}
    for frame, image in enumerate(dataset.iter_images()):
        side["images"].append(dataset.image_dict(dataset.image_row(image.id)))
        element = ElementTree.SubElement(root, "image", id=str(frame), name=image.file_name, width=str(image.width),
                                         height=str(image.height))
        for record, figure in coco_figures(dataset, image.id):
            side["annotations"][str(record["id"])] = annotation_side_record(record)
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
    side = as_mapping(side, f"{source}: meta/coco")
    images = as_sequence(side.get("images"), f"{source}: meta/coco.images")
    for number, image in enumerate(images):
        as_mapping(image, f"{source}: meta/coco.images[{number}]")
    return side, images, as_mapping(side.get("annotations"), f"{source}: meta/coco.annotations")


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
    check_inside(x, y, width, height, f"{where}: point {name}")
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
        compress_masks(groups.values())
        for key in order:
            figure = groups[key]
            if figure["bbox"] is None:
                raise AnnotateError(f"{where}: group {key} has no <box>: every figure needs one")
            figures.append((image.get("id"), figure, as_mapping(side_annotations.get(key),
                                                               f"{source}: meta/coco.annotations[{key}]") or None))
    return rebuild_dataset(images, figures, side, source, IMPORT_HINT.format(source=source))


def read_cvat(path: str | os.PathLike) -> CocoDataset:
    path = Path(path)
    return from_cvat_xml(read_bounded_text(path, "CVAT XML", AnnotateError), str(path))
