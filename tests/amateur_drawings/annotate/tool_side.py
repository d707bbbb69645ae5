"""The tools' side of the interop tests, run by ``tests/real_tools.run_in_venv`` under the venv of the tool it
imports (never under the toolkit's): each command reads a JSON or XML file and writes a JSON or XML file.

    decode-brush IN.json OUT.json   Label Studio's own brush decoder (label_studio_sdk.converter.brush.decode_rle)
                                    on each {"rle", "width", "height"}: the figure's pixels, as flat indices
    read-cvat DIR OUT.json          datumaro's CVAT importer on DIR (annotations.xml + images/): per image its boxes,
                                    masks (flat pixel indices) and points, with their labels, groups and attributes
    write-cvat IN.json OUT_DIR      a datumaro dataset built from IN.json (boxes, masks as row-major runs, one Points
                                    per joint with occluded/outside attributes) exported by datumaro's CVAT exporter
"""

from __future__ import annotations

import json
import sys

import numpy as np


def decode_brush(source: str, out: str) -> None:
    from label_studio_sdk.converter.brush import decode_rle

    masks = []
    for entry in json.load(open(source, encoding="utf-8")):
        rgba = np.reshape(decode_rle(entry["rle"]), (entry["height"], entry["width"], 4))
        masks.append(np.flatnonzero(rgba[:, :, 3] > 0).tolist())  # the alpha channel, as its converter reads it
    json.dump(masks, open(out, "w", encoding="utf-8"))


def read_cvat(folder: str, out: str) -> None:
    import datumaro as dm

    dataset = dm.Dataset.import_from(folder, "cvat")
    labels = dataset.categories()[dm.AnnotationType.label]
    items = []
    for item in dataset:
        height, width = item.media.size
        entry = {"id": item.id, "width": width, "height": height, "boxes": [], "masks": [], "points": []}
        for annotation in item.annotations:
            common = {"label": labels[annotation.label].name, "group": annotation.group,
                      "occluded": bool(annotation.attributes.get("occluded", False))}
            if annotation.type == dm.AnnotationType.bbox:
                entry["boxes"].append({**common, "xywh": [annotation.x, annotation.y, annotation.w, annotation.h]})
            elif annotation.type == dm.AnnotationType.mask:
                entry["masks"].append({**common, "pixels": np.flatnonzero(annotation.image > 0).tolist()})
            elif annotation.type == dm.AnnotationType.points:
                entry["points"].append({**common, "xy": [float(v) for v in annotation.points]})
        items.append(entry)
    json.dump(items, open(out, "w", encoding="utf-8"))


def write_cvat(source: str, out_dir: str) -> None:
    import datumaro as dm

    record = json.load(open(source, encoding="utf-8"))
    names = record["labels"]
    items = []
    for image in record["images"]:
        annotations = []
        for figure in image["figures"]:
            group = figure["group"]
            annotations.append(dm.Bbox(*figure["bbox"], label=names.index(figure["label"]), group=group))
            flat = np.zeros(image["height"] * image["width"], np.uint8)
            position = 0
            for k, run in enumerate(figure["mask_runs"]):  # [zeros, ones, zeros, ...], row-major
                flat[position:position + run] = k % 2
                position += run
            annotations.append(dm.Mask(flat.reshape(image["height"], image["width"]),
                                       label=names.index(figure["label"]), group=group))
            for joint in figure["joints"]:
                annotations.append(dm.Points(joint["xy"], label=names.index(joint["label"]), group=group,
                                             attributes={"occluded": joint["occluded"], "outside": joint["outside"]}))
        items.append(dm.DatasetItem(id=image["file_name"].rsplit(".", 1)[0], annotations=annotations,
                                    media=dm.Image.from_file(path=image["path"], size=(image["height"],
                                                                                        image["width"]))))
    dataset = dm.Dataset.from_iterable(items, categories=names)
    dataset.export(out_dir, "cvat", save_media=False)


if __name__ == "__main__":
    commands = {"decode-brush": decode_brush, "read-cvat": read_cvat, "write-cvat": write_cvat}
    commands[sys.argv[1]](*sys.argv[2:])
