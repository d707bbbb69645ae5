"""COCO -> Label Studio -> COCO and COCO -> CVAT -> COCO lose nothing (coordinates within 1e-6 px); files made in
those tools without our side records still import; Label Studio's brush RLE matches its bit-stream format."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest

from amateur_drawings.annotate import AnnotateError, cvat, labelstudio
from amateur_drawings.cli.main import main
from amateur_drawings.coco import CocoDataset, load_coco
from amateur_drawings.coco.masks import polygons_to_mask, rle_to_mask
from amateur_drawings.synth import SynthConfig, write_dataset


def _mask(annotation: dict, height: int, width: int) -> np.ndarray:
    segmentation = annotation["segmentation"]
    return rle_to_mask(segmentation) if isinstance(segmentation, dict) else polygons_to_mask(segmentation, height,
                                                                                             width)


def assert_same_coco(original: dict, back: dict) -> None:
    """Equal, except that coordinates may differ by rounding (1e-6 px) and RLE masks may change encoding
    (uncompressed -> compressed) while keeping every pixel."""
    for key in ("info", "licenses", "categories", "images"):
        assert back[key] == original[key], key
    sizes = {image["id"]: (image["height"], image["width"]) for image in original["images"]}
    assert [a["id"] for a in back["annotations"]] == [a["id"] for a in original["annotations"]]
    for first, second in zip(original["annotations"], back["annotations"]):
        where = f"annotation {first['id']}"
        plain = lambda a: {k: v for k, v in a.items() if k not in ("bbox", "keypoints", "segmentation")}  # noqa: E731
        assert plain(second) == plain(first), where
        np.testing.assert_allclose(second["bbox"], first["bbox"], atol=1e-6, rtol=0, err_msg=where)
        assert ("keypoints" in second) == ("keypoints" in first), where
        if "keypoints" in first:
            np.testing.assert_allclose(second["keypoints"], first["keypoints"], atol=1e-6, rtol=0, err_msg=where)
        if isinstance(first["segmentation"], list):  # polygons come back as the same vertices
            assert len(second["segmentation"]) == len(first["segmentation"]), where
            for p, q in zip(first["segmentation"], second["segmentation"]):
                np.testing.assert_allclose(q, p, atol=1e-6, rtol=0, err_msg=where)
        else:  # RLE comes back as the same pixels
            assert np.array_equal(_mask(second, *sizes[first["image_id"]]), _mask(first, *sizes[first["image_id"]]))


def round_trip(dataset: CocoDataset, tool: str, tmp_path) -> dict:
    if tool == "labelstudio":
        path = labelstudio.write_label_studio(dataset, tmp_path / "tasks.json")
        json.loads(path.read_text())  # plain JSON
        return labelstudio.read_label_studio(path).to_dict()
    path = cvat.write_cvat(dataset, tmp_path / "annotations.xml")
    ElementTree.parse(path)  # well-formed XML
    return cvat.read_cvat(path).to_dict()


@pytest.mark.parametrize("tool", ["labelstudio", "cvat"])
def test_tiny_coco_round_trips(tool, tiny_coco_dict, tmp_path):
    """Polygons (integer and float), compressed and uncompressed RLE, a crowd annotation without keypoints,
    visibilities 0/1/2, extra keys and unicode file names."""
    original = tiny_coco_dict()
    dataset = CocoDataset.from_dict(original)
    assert_same_coco(dataset.to_dict(), round_trip(dataset, tool, tmp_path))


@pytest.mark.parametrize("tool", ["labelstudio", "cvat"])
def test_synthetic_set_round_trips(tool, tmp_path):
    config = SynthConfig.model_validate({"photo": {"image_long_side_px": 200}})
    path = write_dataset(tmp_path / "synth", 4, seed=3, workers=1, config=config, noisy=False, progress=False)
    dataset = load_coco(path)
    assert_same_coco(dataset.to_dict(), round_trip(dataset, tool, tmp_path))


@pytest.mark.parametrize("tool", ["labelstudio", "cvat"])
def test_cli_export_then_import(tool, tiny_coco_dict, write_coco, tmp_path, capsys):
    source = write_coco(tiny_coco_dict())
    exported = tmp_path / ("tasks.json" if tool == "labelstudio" else "annotations.xml")
    assert main(["annotate", str(source), "--export", tool, "--out", str(exported)]) == 0
    assert main(["annotate", str(exported), "--import", tool, "--out", str(tmp_path / "back.json")]) == 0
    assert_same_coco(load_coco(source).to_dict(), load_coco(tmp_path / "back.json").to_dict())
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["annotations"] == 4


def test_label_studio_rle_bit_stream():
    # One figure pixel: 4 RGBA values of 255 -> header (32-bit count 4, word size 8 - 1, run sizes 3, 4, 8, 16
    # less one) then one repeated run ("1", size index 00, length 4 - 1 in 3 bits, the word 255), zero-padded.
    bits = f"{4:032b}" + "00111" + "0010" + "0011" + "0111" + "1111" + "1" + "00" + "011" + "11111111"
    bits += "0" * (-len(bits) % 8)
    expected = list(int(bits, 2).to_bytes(len(bits) // 8, "big"))
    assert labelstudio.label_studio_rle_encode(np.ones((1, 1), bool)) == expected
    assert labelstudio.label_studio_rle_decode(expected, 1, 1).tolist() == [[True]]
    # A literal run (flag 0) of 4 words, as Label Studio's own browser encoder writes: alpha 0 255 0 255 on 1x4.
    literal = f"{16:032b}" + "00111" + "0010" + "0011" + "0111" + "1111"
    literal += "1" + "01" + f"{7:04b}" + "00000000"  # 8 zeros: pixels 0 and 1 ... then per-pixel words below
    literal += "0" + "00" + "011" + "11111111" * 4   # pixel 2: four literal 255s
    literal += "1" + "00" + "011" + "00000000"       # pixel 3: zeros
    literal += "0" * (-len(literal) % 8)
    stream = list(int(literal, 2).to_bytes(len(literal) // 8, "big"))
    assert labelstudio.label_studio_rle_decode(stream, 1, 4).tolist() == [[False, False, True, False]]
    # Long runs are split at 2**16 values.
    mask = np.zeros((300, 300), bool)
    mask[10:290, 5:295] = True
    mask[100:200, 100:200] = False
    assert np.array_equal(labelstudio.label_studio_rle_decode(labelstudio.label_studio_rle_encode(mask), 300, 300), mask)
    with pytest.raises(AnnotateError, match="a 300x299 RGBA image"):
        labelstudio.label_studio_rle_decode(labelstudio.label_studio_rle_encode(mask), 299, 300)


def test_label_studio_tasks_made_in_label_studio_import(tmp_path):
    """Tasks without our ``data.coco`` record (as a project started in Label Studio exports them)."""
    mask = np.zeros((40, 50), bool)
    mask[10:30, 20:35] = True
    result = lambda kind, value, **extra: {"type": kind, "value": value, "original_width": 50,  # noqa: E731
                                           "original_height": 40, "to_name": "image", **extra}
    tasks = [{"id": 7, "data": {"image": "/data/local-files/?d=drawings/kid.png"}, "annotations": [{"result": [
        result("rectanglelabels", {"x": 40, "y": 25, "width": 30, "height": 50, "rectanglelabels": ["human figure"]},
               id="box1"),
        result("brushlabels", {"format": "rle", "rle": labelstudio.label_studio_rle_encode(mask),
                               "brushlabels": ["human figure"]}, id="m1"),
        result("keypointlabels", {"x": 50, "y": 50, "width": 0.5, "keypointlabels": ["nose"]}, id="k1"),
        result("keypointlabels", {"x": 60, "y": 75, "width": 0.5, "keypointlabels": ["left_ankle"]}, id="k2",
               meta={"text": ["hidden"]}),
    ]}]}]
    dataset = labelstudio.from_label_studio(tasks)
    image = dataset.image(7)
    assert (image.file_name, image.width, image.height) == ("drawings/kid.png", 50, 40)
    annotation = dataset.annotations_for(7)[0]
    np.testing.assert_allclose(annotation.bbox_xywh, [20, 10, 15, 20])
    assert np.array_equal(annotation.mask(40, 50), mask) and annotation.area == mask.sum()
    assert annotation.keypoints[0].tolist() == [25, 20, 2] and annotation.keypoints[15].tolist() == [30, 30, 1]
    assert annotation.num_keypoints == 2
    two_boxes = json.loads(json.dumps(tasks))
    two_boxes[0]["annotations"][0]["result"].append(dict(two_boxes[0]["annotations"][0]["result"][0], id="box2"))
    with pytest.raises(AnnotateError, match="belongs to no box"):
        labelstudio.from_label_studio(two_boxes)


def test_cvat_xml_made_in_cvat_imports_and_bad_files_are_named(tmp_path):
    xml = """<?xml version="1.0"?><annotations><version>1.1</version>
      <image id="0" name="a.png" width="20" height="10">
        <box label="human figure" occluded="0" xtl="2" ytl="1" xbr="12.5" ybr="9" group_id="3"/>
        <mask label="human figure" rle="1, 2, 0, 3" left="4" top="2" width="3" height="2" group_id="3"/>
        <skeleton label="human figure skeleton" group_id="3">
          <points label="nose" outside="0" occluded="1" points="5.5,3"/>
          <points label="left_eye" outside="1" occluded="0" points="0,0"/>
        </skeleton>
      </image></annotations>"""
    dataset = cvat.from_cvat_xml(xml)
    annotation = dataset.annotations_for(1)[0]
    np.testing.assert_allclose(annotation.bbox_xywh, [2, 1, 10.5, 8])
    expected = np.zeros((10, 20), bool)
    expected[2, 5:7] = True
    expected[3, 4:7] = True
    assert np.array_equal(annotation.mask(10, 20), expected)
    assert annotation.keypoints[0].tolist() == [5.5, 3, 1] and annotation.keypoints[1].tolist() == [0, 0, 0]
    path = tmp_path / "broken.xml"
    path.write_text("<annotations><image name='a' width='x' height='2'/></annotations>")
    with pytest.raises(AnnotateError, match=r"broken.xml: image 'a': width and height must be integers"):
        cvat.read_cvat(path)
    path.write_text("{}")
    with pytest.raises(AnnotateError, match="broken.xml: not CVAT XML"):
        cvat.read_cvat(path)


def test_label_studio_image_names_keep_enough_of_their_path():
    names = labelstudio.label_studio_image_names
    assert names(["char1/texture.png", "char2/texture.png"]) == ["char1/texture.png", "char2/texture.png"]
    assert names(["/data/local-files/?d=chars%2Fchar1%2Ftexture.png", "/data/local-files/?d=chars/char2/texture.png"]
                 ) == ["chars/char1/texture.png", "chars/char2/texture.png"]
    assert names(["/data/upload/3/1a2b3c4d-texture.png"]) == ["3/1a2b3c4d-texture.png"]
    assert names(["http://127.0.0.1:8000/static/chars/char1/texture.png",
                  "http://127.0.0.1:8000/static/chars/char2/texture.png",
                  "s3://bucket/a/b/kid.png"]) == ["char1/texture.png", "char2/texture.png", "b/kid.png"]
    assert names(["https://host/x/kid.png", "https://host/y/kid.png?token=1"]) == ["x/kid.png", "y/kid.png"]
    assert names(["https://host/same.png", "https://host/same.png"]) == ["same.png", "same.png"]  # the checks say so
    assert names(["https://host/a/x/kid.png", "https://host/a/x/kid.png", "https://host/a/y/kid.png"]) == [
        "x/kid.png", "x/kid.png", "y/kid.png"]


@pytest.mark.parametrize("prefix", ["", "/data/local-files/?d=", "http://127.0.0.1:8081/files/characters/"])
def test_characters_without_side_records_import_with_their_folders(prefix, sample_data_dir, tmp_path, capsys):
    """The shipped characters exported for Label Studio, then stripped of our ``data.coco`` record (as tasks made in
    Label Studio come): every ``char*/texture.png`` keeps its folder, so no two images are named ``texture.png``."""
    from amateur_drawings.dataset_tools.character_coco import characters_to_coco

    source = CocoDataset.from_dict(characters_to_coco([sample_data_dir / "characters"]))
    tasks = labelstudio.to_label_studio(source, image_url_prefix=prefix)
    for task in tasks:
        del task["data"]["coco"]
    path = tmp_path / "tasks.json"
    path.write_text(json.dumps(tasks))
    assert main(["annotate", str(path), "--import", "labelstudio", "--out", str(tmp_path / "back.json")]) == 0
    back = load_coco(tmp_path / "back.json")
    assert [image.file_name for image in back.iter_images()] == ["char1/texture.png", "char2/texture.png",
                                                                "char3/texture.png"]
    for image in source.iter_images():
        original, imported = source.annotations_for(image.id)[0], back.annotations_for(image.id)[0]
        np.testing.assert_allclose(imported.bbox_xywh, original.bbox_xywh, atol=1e-6)
        assert np.array_equal(imported.mask(image.height, image.width), original.mask(image.height, image.width))
        np.testing.assert_allclose(imported.keypoints, original.keypoints, atol=1e-6)
    # two tasks naming one image: the error says where the names come from, not to validate a file never written
    tasks[1]["data"]["image"] = tasks[0]["data"]["image"]
    path.write_text(json.dumps(tasks))
    capsys.readouterr()
    assert main(["annotate", str(path), "--import", "labelstudio", "--out", str(tmp_path / "again.json")]) == 1
    error = capsys.readouterr().err
    assert "duplicate file_name 'char1/texture.png'" in error and "data validate" not in error
    assert "no COCO file was written" in error and "data.image" in error
    assert not (tmp_path / "again.json").exists()


def test_cvat_points_one_per_joint_as_datumaro_writes_them():
    """No <skeleton>: a top-level <points> per joint, joined by group_id, or to the image's only figure."""
    def xml(points: str, boxes: str = '<box label="human figure" xtl="2" ytl="1" xbr="12" ybr="9" group_id="4"/>'):
        return f"""<annotations><version>1.1</version><image id="0" name="a.png" width="20" height="10">{boxes}
            {points}</image></annotations>"""

    grouped = ('<points label="nose" occluded="0" outside="0" points="5.50,3.00" group_id="4"/>'
               '<points label="left_eye" occluded="1" outside="0" points="6.00,2.00" group_id="4"/>'
               '<points label="right_eye" occluded="0" outside="1" points="0.00,0.00" group_id="4"/>')
    keypoints = cvat.from_cvat_xml(xml(grouped)).annotations_for(1)[0].keypoints
    assert keypoints[:3].tolist() == [[5.5, 3, 2], [6, 2, 1], [0, 0, 0]] and not keypoints[3:].any()
    ungrouped = grouped.replace(' group_id="4"', "")
    assert cvat.from_cvat_xml(xml(ungrouped)).annotations_for(1)[0].keypoints.tolist() == keypoints.tolist()
    two_figures = '<box label="human figure" xtl="2" ytl="1" xbr="12" ybr="9" group_id="4"/>' \
                  '<box label="human figure" xtl="0" ytl="0" xbr="5" ybr="5" group_id="5"/>'
    with pytest.raises(AnnotateError, match="without group_id on an image of 2 figures"):
        cvat.from_cvat_xml(xml(ungrouped, two_figures))
    with pytest.raises(AnnotateError, match="no <box> has group_id 9"):
        cvat.from_cvat_xml(xml(grouped.replace('group_id="4"', 'group_id="9"')))
