"""Issue 21, tracebacks where a one-line error belongs: Label Studio and CVAT files with missing or mistyped
fields, ONNX models whose input or pose metadata break the contract, ``annotate --port 99999`` or a port in use,
and ``Content-Length: abc`` (answered with HTTP 500). Each now gives an error of the toolkit's family naming the
file and the field."""

from __future__ import annotations

import http.client
import json
import shutil
import socket

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from amateur_drawings.cli.main import main
from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.inference.metadata import pose_metadata
from amateur_drawings.sample_data import CHARACTERS_DIR
from onnx_stand_ins import constant_model

BOX = {"id": "r", "type": "rectanglelabels", "original_width": 10, "original_height": 10,
       "value": {"x": 0, "y": 0, "width": 50, "height": 50}}


def _task(*results, **task) -> list:
    return [{"id": 1, "data": {"image": "/data/a.png"}, "annotations": [{"result": list(results)}], **task}]


@pytest.mark.parametrize("tasks, fragment", [
    (_task({**BOX, "value": None}), "value"),
    (_task({**BOX, "value": {"x": "a", "y": 0, "width": 1, "height": 1}}), "value.x"),
    (_task({**BOX, "value": {"y": 0, "width": 1, "height": 1}}), "value.x"),
    (_task(BOX, {"id": "k", "parentID": "r", "type": "keypointlabels", "value": {"keypointlabels": ["nose"]}}),
     "value.x"),
    (_task(BOX, {"id": "p", "parentID": "r", "type": "polygonlabels", "value": {"points": [[1, "x"]]}}),
     "value.points"),
    (_task(BOX, {"id": "p", "parentID": "r", "type": "polygonlabels", "value": {"points": 5}}), "value.points"),
    (_task(BOX, {"id": "m", "parentID": "r", "type": "brushlabels", "value": {"rle": "abc"}}), "rle"),
    (_task(BOX, annotations="x"), "annotations"),
    (_task(BOX, data={"image": 3}), "data.image"),
    (_task({**BOX, "original_width": "wide"}), "original_width"),
    (_task({**BOX, "original_width": -4}), "original_width"),
    (_task(BOX, {"id": "k", "parentID": "r", "type": "keypointlabels",
                 "value": {"x": 1e9, "y": 0, "keypointlabels": ["nose"]}}), "outside the 10x10 image"),
    # found by bench/fuzz_parsers.py and a sweep of one hostile value per field (not in the issue):
    (_task(BOX, None), "result 1"),
    (_task({**BOX, "value": {"x": 2 ** 64, "y": 0, "width": 1, "height": 1}}), "bbox"),
    (_task(BOX, data={"image": "a.png", "coco": {"image": {"id": [], "file_name": "a", "width": 9, "height": 9}}}),
     "id"),
], ids=["value-null", "x-string", "x-missing", "keypoint-no-x", "points-string", "points-number", "rle-string",
        "annotations-string", "image-number", "width-string", "width-negative", "keypoint-far-outside",
        "result-null", "x-beyond-double", "image-id-list"])
def test_label_studio_fields(tmp_path, capsys, tasks, fragment):
    (tmp_path / "tasks.json").write_text(json.dumps(tasks))
    code = main(["annotate", str(tmp_path / "tasks.json"), "--import", "labelstudio", "--out",
                 str(tmp_path / "out.json")])
    err = capsys.readouterr().err
    assert code == 1 and err.startswith("error: ") and "tasks.json" in err and fragment in err, err


IMAGE = '<image id="0" name="a.png" width="10" height="10">'
CVAT_BOX = '<box label="human figure" xtl="0" ytl="0" xbr="5" ybr="5" group_id="1"/>'


@pytest.mark.parametrize("body, fragment", [
    (f'{IMAGE}<box label="human figure" ytl="0" xbr="5" ybr="5" group_id="1"/></image>', "xtl"),
    (f'{IMAGE}<box label="human figure" xtl="a" ytl="0" xbr="5" ybr="5" group_id="1"/></image>', "xtl"),
    (f'{IMAGE}{CVAT_BOX}<mask rle="4" left="0" top="0" width="x" height="2" group_id="1"/></image>', "width"),
    (f'{IMAGE}{CVAT_BOX}<mask rle="4" left="0" top="0" height="2" group_id="1"/></image>', "width"),
    (f'{IMAGE}{CVAT_BOX}<mask rle="4" left="0" top="0" width="-2" height="-2" group_id="1"/></image>', "leaves"),
    (f'{IMAGE}{CVAT_BOX}<mask rle="4" left="nan" top="0" width="2" height="2" group_id="1"/></image>', "left"),
    ('<image id="0" name="a.png" width="-10" height="10">' + CVAT_BOX + "</image>", "width"),
    (f'{IMAGE}{CVAT_BOX}<skeleton group_id="1"><points label="nose" points="1"/></skeleton></image>', "points"),
    (f'<meta><coco>not json</coco></meta>{IMAGE}{CVAT_BOX}</image>', "meta/coco is not JSON"),
    (f'<meta><coco>[1, 2]</coco></meta>{IMAGE}{CVAT_BOX}</image>', "meta/coco"),
    (f'<meta><coco>{{"images": [5]}}</coco></meta>{IMAGE}{CVAT_BOX}</image>', "meta/coco.images[0]"),
], ids=["box-missing", "box-text", "mask-width-text", "mask-width-missing", "mask-negative", "mask-nan",
        "image-negative", "point-one-number", "coco-not-json", "coco-list", "coco-image-number"])
def test_cvat_fields(tmp_path, capsys, body, fragment):
    (tmp_path / "a.xml").write_text(f"<annotations>{body}</annotations>")
    code = main(["annotate", str(tmp_path / "a.xml"), "--import", "cvat", "--out", str(tmp_path / "out.json")])
    err = capsys.readouterr().err
    assert code == 1 and err.startswith("error: ") and "a.xml" in err and fragment in err, err


def _pose_model(path, **changes) -> str:
    metadata = {**pose_metadata("stand-in", (192, 256), 4), **changes}
    return constant_model(path, {"heatmaps": np.zeros((1, 17, 64, 48), np.float32)}, [1, 3, 256, 192], metadata)


@pytest.mark.parametrize("changes, fragment", [
    ({"flip_index": '["a"]'}, "flip_index"), ({"input_size_wh": "[0, 0]"}, "input_size_wh"),
    ({"input_size_wh": "[100000, 100000]"}, "input_size_wh"), ({"normalization_std": "[0, 0, 0]"},
                                                                "normalization_std"),
    ({"heatmap_stride": "0"}, "heatmap_stride"), ({"heatmap_stride": "nan"}, "heatmap_stride"),
    ({"aspect_ratio_wh": "abc"}, "aspect_ratio_wh"), ({"normalization_mean": '["x", 0, 0]'}, "normalization_mean"),
    ({"keypoint_names": "0"}, "keypoint_names"),  # found by bench/fuzz_parsers.py (TypeError before)
], ids=["flip-letters", "input-zero", "input-huge", "std-zero", "stride-zero", "stride-nan", "aspect-text",
        "mean-text", "names-number"])
def test_pose_metadata_values(tmp_path, changes, fragment):
    from amateur_drawings.inference.pose import PosePredictor

    path = _pose_model(tmp_path / "pose.onnx", **changes)
    with pytest.raises(AmateurDrawingsError, match=fragment) as caught:
        PosePredictor.from_onnx(path)
    assert "pose.onnx" in str(caught.value)


@pytest.mark.parametrize("value", ['[100000, 32]', '[33, 32]', '[0, 0]', '"800x1312"', '[64]'],
                         ids=["huge", "not-32", "zero", "text", "one-side"])
def test_fixed_size_detector_metadata_values(tmp_path, value):
    """A fixed-size detector's ``input_hw`` (``export --fixed-size``) is checked against its limit before an input
    is allocated from it: one line naming the model and the field."""
    from amateur_drawings.inference.detector import DetectorPredictor
    from amateur_drawings.inference.metadata import detector_metadata

    metadata = {**detector_metadata("stand-in", 0.5, input_hw=(64, 96)), "input_hw": value}
    path = constant_model(tmp_path / "detector.onnx", {
        "boxes": np.zeros((0, 4), np.float32), "labels": np.zeros(0, np.int64), "scores": np.zeros(0, np.float32),
        "masks": np.zeros((0, 1, 64, 96), np.float32)}, [3, 64, 96], metadata)
    with pytest.raises(AmateurDrawingsError, match=r"detector\.onnx.*input_hw") as caught:
        DetectorPredictor.from_onnx(path)
    assert "\n" not in str(caught.value)


def test_an_onnx_input_not_named_as_the_metadata_says(tmp_path):
    from amateur_drawings.inference.pose import PosePredictor

    node = helper.make_node("Constant", [], ["heatmaps"], value=numpy_helper.from_array(
        np.zeros((1, 17, 64, 48), np.float32), name="h"))
    graph = helper.make_graph([node], "g", [helper.make_tensor_value_info("pixels", TensorProto.FLOAT, [1, 3, 256, 192])],
                              [helper.make_tensor_value_info("heatmaps", TensorProto.FLOAT, [1, 17, 64, 48])])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    helper.set_model_props(model, pose_metadata("stand-in", (192, 256), 4))
    onnx.save(model, str(tmp_path / "renamed.onnx"))
    with pytest.raises(AmateurDrawingsError, match=r"renamed.onnx: the model's inputs are \['pixels'\]"):
        PosePredictor.from_onnx(tmp_path / "renamed.onnx")


def test_external_data_outside_the_model_folder_is_refused_before_onnxruntime(tmp_path):
    """Held before (onnxruntime 1.32 refuses it itself); now also checked by us, for older runtimes."""
    from amateur_drawings.inference.sessions import check_external_data, onnx_session

    (tmp_path / "secret.bin").write_bytes(np.zeros(4, np.float32).tobytes())
    (tmp_path / "models").mkdir()
    tensor = numpy_helper.from_array(np.zeros(4, np.float32), name="w")
    tensor.ClearField("raw_data")
    tensor.data_location = TensorProto.EXTERNAL
    for key, value in (("location", "../secret.bin"), ("offset", "0"), ("length", "16")):
        entry = tensor.external_data.add()
        entry.key, entry.value = key, value
    node = helper.make_node("Add", ["image", "w"], ["heatmaps"])
    graph = helper.make_graph([node], "g", [helper.make_tensor_value_info("image", TensorProto.FLOAT, [4])],
                              [helper.make_tensor_value_info("heatmaps", TensorProto.FLOAT, [4])], [tensor])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    path = tmp_path / "models" / "m.onnx"
    onnx.save(model, str(path))
    with pytest.raises(AmateurDrawingsError, match="outside the model's folder"):
        check_external_data(path)
    with pytest.raises(AmateurDrawingsError, match="m.onnx"):
        onnx_session(path)


@pytest.fixture
def character(tmp_path):
    folder = tmp_path / "char"
    shutil.copytree(CHARACTERS_DIR / "char2", folder)
    return folder


def test_annotate_port_out_of_range_and_in_use(character, capsys):
    assert main(["annotate", str(character), "--port", "99999", "--no-browser"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "--port 99999" in err, err
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["annotate", str(character), "--port", str(port), "--no-browser"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and f"127.0.0.1:{port}" in err, err


@pytest.mark.parametrize("length", ["abc", "-5", "1e3", "99999999999999999999"])
def test_a_bad_content_length_is_answered_400(character, length):
    from amateur_drawings.annotate import CharacterSource, EditorServer

    with EditorServer(CharacterSource(character)) as server:
        connection = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
        connection.putrequest("POST", "/api/save", skip_host=True)
        connection.putheader("Host", f"127.0.0.1:{server.port}")
        connection.putheader("X-Annotate-Token", server.token)
        connection.putheader("Content-Length", length)
        connection.endheaders()
        response = connection.getresponse()
        body = json.loads(response.read())
        connection.close()
    assert response.status == 400 and "Content-Length" in body["error"], body


@pytest.mark.parametrize("args, text", [
    (["annotate", "{f}", "--import", "labelstudio", "--out", "{o}"], "[" * 100000 + "]" * 100000),
    (["data", "validate", "{f}"], '{"images": ' + "[" * 100000 + "]" * 100000 + "}"),
], ids=["label-studio", "coco"])
def test_json_nested_thousands_deep(tmp_path, capsys, args, text):
    """Not in the issue: JSON arrays nested 100,000 deep gave a RecursionError traceback."""
    (tmp_path / "deep.json").write_text(text)
    code = main([a.format(f=tmp_path / "deep.json", o=tmp_path / "out.json") for a in args])
    err = capsys.readouterr().err
    assert code == 1 and err.startswith("error: ") and "deep.json" in err and "nested too deeply" in err, err


def test_a_decisions_export_or_log_nested_thousands_deep_is_named(tmp_path):
    """A review page's export (a downloaded, untrusted file) and the decision log it is appended to: a RecursionError
    in either becomes a one-line error naming the file (and the log's line), not the CLI's catch-all."""
    from amateur_drawings.review.decisions import DecisionError, read_export, read_log_records

    deep = "[" * 100000 + "]" * 100000
    (tmp_path / "export.json").write_text(deep)
    with pytest.raises(DecisionError, match=r"export\.json: cannot read decisions: values nested too deeply"):
        read_export(tmp_path / "export.json", "clean", "run", "the review")
    (tmp_path / "decisions.jsonl").write_text('{"a": 1}\n' + deep + "\n")
    with pytest.raises(DecisionError, match=r"decisions\.jsonl:2: values nested too deeply"):
        read_log_records(tmp_path / "decisions.jsonl")


def test_results_split_and_ids_files_nested_thousands_deep_are_named(tmp_path, tiny_coco_dict, capsys):
    """A COCO results file, a split manifest and an --ids file come from elsewhere: nested 100,000 deep, each is a
    one-line error naming the file."""
    from amateur_drawings.coco.results import read_results_json
    from amateur_drawings.dataset_tools.splits import load_split

    (tmp_path / "deep.json").write_text("[" * 100000 + "]" * 100000)
    for read in (read_results_json, load_split):
        with pytest.raises(AmateurDrawingsError, match=r"deep\.json: .*nested too deeply"):
            read(tmp_path / "deep.json")
    (tmp_path / "ann.json").write_text(json.dumps(tiny_coco_dict()))
    code = main(["data", "split", str(tmp_path / "ann.json"), "--out", str(tmp_path / "splits"), "--clean-ids",
                 str(tmp_path / "deep.json")])
    err = capsys.readouterr().err
    assert code == 1 and err.startswith("error: ") and "deep.json" in err and "nested too deeply" in err, err
