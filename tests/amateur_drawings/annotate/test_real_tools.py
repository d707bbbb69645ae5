"""The shipped characters through the real tools, not our own reader: a Label Studio server started here (its own
venv, 127.0.0.1, a local test user) takes our export through its API and gives it back through its exports; datumaro
(CVAT's dataset framework, its own venv) reads our CVAT XML, and our reader reads the CVAT XML datumaro writes.
Boxes must come back within 1 px, masks with IoU >= 0.99 and labelled joints exactly.

The first test that needs a tool's venv builds it (``real_tools.ensure_tool``: once per machine, under a file lock, so
both of pytest-xdist's workers can ask; ``.ci/run`` builds them ahead, while the toolkit installs); a venv that cannot
be built fails the test, never skips it."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import urllib.parse
from pathlib import Path

import numpy as np
import pytest

import real_tools
from amateur_drawings.annotate.records import mask_to_runs
from amateur_drawings.cli.main import main
from amateur_drawings.coco import CocoDataset, load_coco
from amateur_drawings.coco.schema import CATEGORY_NAME, KEYPOINT_NAMES
from amateur_drawings.dataset_tools.character_coco import characters_to_coco

TOOL_SIDE = Path(__file__).with_name("tool_side.py")
CHARACTERS = ("char1", "char2", "char3")


def tool_venv(tool: str) -> Path:
    """The tool's venv, built here on first use (minutes: a test waits for it; the other worker waits on the lock)."""
    try:
        return real_tools.ensure_tool(tool)
    except (OSError, RuntimeError, subprocess.SubprocessError) as error:
        pytest.fail(f"{tool}: building {real_tools.venv_path(tool)} failed: {error}")


def test_of_processes_asking_at_once_one_builds_and_all_get_what_it_built(tmp_path):
    """real_tools.build_once under pytest-xdist: three processes ask for the same thing at once; one builds (slowly),
    the others wait for it and never see it half-built; a build that fails is done again by the next caller."""
    script = tmp_path / "ask.py"
    script.write_text(
        "import sys, time; from pathlib import Path\n"
        f"sys.path.insert(0, {str(Path(real_tools.__file__).parent)!r})\n"
        "import real_tools\n"
        "work = Path(sys.argv[1]); done = work / 'done'\n"
        "def build():\n"
        "    with open(work / 'builds', 'a') as log: log.write('b')\n"
        "    if sys.argv[2] == 'die': raise SystemExit(3)\n"
        "    time.sleep(1.0); done.write_text('ok')\n"
        "print(real_tools.build_once(work / 'lock', lambda: done.read_text() if done.exists() else None, build))\n")
    asks = [subprocess.Popen([sys.executable, str(script), str(tmp_path), "build"], stdout=subprocess.PIPE, text=True)
            for _ in range(3)]
    assert [ask.communicate(timeout=60)[0].strip() for ask in asks] == ["ok"] * 3
    assert (tmp_path / "builds").read_text() == "b"  # one build for three processes

    (tmp_path / "done").unlink()
    (tmp_path / "builds").unlink()
    dying = subprocess.run([sys.executable, str(script), str(tmp_path), "die"], capture_output=True, timeout=60)
    assert dying.returncode == 3
    again = subprocess.run([sys.executable, str(script), str(tmp_path), "build"], capture_output=True, text=True,
                           timeout=60)
    assert again.stdout.strip() == "ok" and (tmp_path / "builds").read_text() == "bb"


@pytest.fixture(scope="module")
def characters(sample_data_dir, tmp_path_factory) -> tuple[Path, CocoDataset]:
    """The shipped characters as one COCO file (``char1/texture.png``, ...: RLE masks, 13 labelled joints each)."""
    folder = tmp_path_factory.mktemp("characters")
    path = folder / "characters.json"
    assert main(["data", "from-characters", str(sample_data_dir / "characters"), "--out", str(path)]) == 0
    return path, load_coco(path)


def iou(first: np.ndarray, second: np.ndarray) -> float:
    return float((first & second).sum() / max(1, (first | second).sum()))


def assert_same_figures(source: CocoDataset, back: CocoDataset, where: str) -> dict:
    """Image by image (by file name): boxes within 1 px, mask IoU >= 0.99, the same joints labelled, at the same
    place exactly. Returns the worst box error and the lowest IoU seen."""
    names = {image.file_name: image for image in back.iter_images()}
    assert sorted(names) == sorted(image.file_name for image in source.iter_images()), where
    worst = {"box_px": 0.0, "mask_iou": 1.0}
    for image in source.iter_images():
        original, imported = source.annotations_for(image.id), back.annotations_for(names[image.file_name].id)
        assert len(imported) == len(original), f"{where}: {image.file_name}"
        for first, second in zip(original, imported):
            error = float(np.abs(np.asarray(second.bbox_xywh) - np.asarray(first.bbox_xywh)).max())
            overlap = iou(first.mask(image.height, image.width), second.mask(image.height, image.width))
            assert error <= 1.0 and overlap >= 0.99, f"{where}: {image.file_name}: box {error} px, IoU {overlap}"
            assert np.array_equal(second.keypoints[:, 2], first.keypoints[:, 2]), f"{where}: {image.file_name}"
            labelled = first.keypoints[:, 2] > 0
            np.testing.assert_allclose(second.keypoints[labelled, :2], first.keypoints[labelled, :2], rtol=0,
                                       atol=1e-6, err_msg=f"{where}: {image.file_name}")
            worst = {"box_px": max(worst["box_px"], error), "mask_iou": min(worst["mask_iou"], overlap)}
    return worst


# --- Label Studio -----------------------------------------------------------------------------------------------------
def export_json(server: real_tools.LabelStudio, project: int, path: Path) -> Path:
    path.write_bytes(server.call("GET", f"/api/projects/{project}/export?exportType=JSON"))
    return path


def test_the_characters_round_trip_through_a_running_label_studio(characters, sample_data_dir, tmp_path):
    venv = tool_venv("label-studio")
    coco_path, source = characters
    tasks_path = tmp_path / "tasks.json"
    # the documented commands: export with Label Studio's local-files address (document root = sample_data/)
    assert main(["annotate", str(coco_path), "--export", "labelstudio", "--out", str(tasks_path),
                 "--image-url-prefix", "/data/local-files/?d=characters/"]) == 0
    label_config = tasks_path.with_suffix(".label_config.xml").read_text(encoding="utf-8")
    tasks = json.loads(tasks_path.read_text(encoding="utf-8"))
    with real_tools.label_studio_server(venv, tmp_path, sample_data_dir) as server:
        project = server.json("POST", "/api/projects", {"title": "amateur-drawings characters",
                                                        "label_config": label_config})["id"]
        # Label Studio serves /data/local-files/ only below a project's local storage (Settings > Cloud Storage)
        server.json("POST", "/api/storages/localfiles", {"project": project, "title": "characters",
                                                          "path": str(sample_data_dir / "characters"),
                                                          "use_blob_urls": False})
        imported = server.json("POST", f"/api/projects/{project}/import", tasks)
        assert (imported["task_count"], imported["annotation_count"]) == (3, 3)
        exported = export_json(server, project, tmp_path / "label_studio_export.json")
        # the same project's tasks, as made in Label Studio: no data.coco record of ours
        bare = json.loads(json.dumps(tasks))
        for task in bare:
            del task["data"]["coco"]
        bare_project = server.json("POST", "/api/projects", {"title": "made in Label Studio",
                                                             "label_config": label_config})["id"]
        server.call("POST", f"/api/projects/{bare_project}/import", bare)
        bare_exported = export_json(server, bare_project, tmp_path / "label_studio_bare_export.json")
        # Label Studio serves each image at the address the task names
        for task in tasks:
            served = server.call("GET", task["data"]["image"])
            name = urllib.parse.unquote(task["data"]["image"].split("?d=", 1)[1])
            assert served == (sample_data_dir / name).read_bytes(), name
        # Label Studio's own COCO export (its converter, not ours): a zip with result.json
        coco_zip = server.call("GET", f"/api/projects/{project}/export?exportType=COCO")

    back_path = tmp_path / "back.json"
    assert main(["annotate", str(exported), "--import", "labelstudio", "--out", str(back_path)]) == 0
    back = load_coco(back_path)
    assert assert_same_figures(source, back, "Label Studio JSON export") == {"box_px": 0.0, "mask_iou": 1.0}
    assert back.to_dict()["images"] == source.to_dict()["images"]  # ids, names, sizes, attributes
    assert main(["annotate", str(bare_exported), "--import", "labelstudio", "--out", str(tmp_path / "bare.json")]) == 0
    bare_back = load_coco(tmp_path / "bare.json")
    assert [image.file_name for image in bare_back.iter_images()] == [f"characters/{c}/texture.png"
                                                                      for c in CHARACTERS]
    renamed = CocoDataset.from_dict({**source.to_dict(), "images": [
        {**image, "file_name": f"characters/{image['file_name']}"} for image in source.to_dict()["images"]]})
    assert_same_figures(renamed, bare_back, "Label Studio JSON export of tasks without data.coco")

    # Label Studio's own brush decoder reads our masks as the same pixels
    brushes = [{"rle": result["value"]["rle"], "width": result["original_width"], "height": result["original_height"]}
               for task in json.loads(exported.read_text()) for result in task["annotations"][0]["result"]
               if result["type"] == "brushlabels"]
    (tmp_path / "brushes.json").write_text(json.dumps(brushes))
    real_tools.run_in_venv(venv, TOOL_SIDE, "decode-brush", str(tmp_path / "brushes.json"),
                           str(tmp_path / "decoded.json"))
    for image, pixels in zip(source.iter_images(), json.loads((tmp_path / "decoded.json").read_text())):
        ours = source.annotations_for(image.id)[0].mask(image.height, image.width)
        theirs = np.zeros(image.height * image.width, bool)
        theirs[pixels] = True
        assert iou(ours, theirs.reshape(ours.shape)) == 1.0, image.file_name  # the same pixels

    # ... and its COCO converter puts our boxes and joints on the same pixels (it rounds joints to whole pixels and
    # leaves brush masks out: the JSON export above is the one to import)
    import io
    import zipfile

    theirs = json.loads(zipfile.ZipFile(io.BytesIO(coco_zip)).read("result.json"))
    figure_category = next(c["id"] for c in theirs["categories"] if c["name"] == CATEGORY_NAME)
    for image, their_image in zip(source.iter_images(), theirs["images"]):
        annotation = source.annotations_for(image.id)[0]
        records = [a for a in theirs["annotations"] if a["image_id"] == their_image["id"]]
        box = next(a["bbox"] for a in records if a["category_id"] == figure_category)
        assert np.abs(np.asarray(box) - annotation.bbox_xywh).max() <= 1.0, image.file_name
        joints = np.asarray(next(a["keypoints"] for a in records if "keypoints" in a), float).reshape(-1, 3)
        labelled = annotation.keypoints[:, 2] > 0
        assert np.array_equal(joints[:, 2] > 0, labelled), image.file_name
        assert np.abs(joints[labelled, :2] - annotation.keypoints[labelled, :2]).max() <= 1.0, image.file_name


# --- CVAT via datumaro ------------------------------------------------------------------------------------------------
def test_datumaro_reads_our_cvat_xml(characters, sample_data_dir, tmp_path):
    venv = tool_venv("datumaro")
    coco_path, source = characters
    folder = tmp_path / "cvat"
    shutil.copytree(sample_data_dir / "characters", folder / "images")  # datumaro opens every image it lists
    assert main(["annotate", str(coco_path), "--export", "cvat", "--out", str(folder / "annotations.xml")]) == 0
    real_tools.run_in_venv(venv, TOOL_SIDE, "read-cvat", str(folder), str(tmp_path / "datumaro.json"))
    items = {item["id"]: item for item in json.loads((tmp_path / "datumaro.json").read_text())}
    assert sorted(items) == [f"{c}/texture" for c in CHARACTERS]
    for image in source.iter_images():
        item = items[image.file_name.rsplit(".", 1)[0]]
        annotation = source.annotations_for(image.id)[0]
        assert (item["width"], item["height"]) == (image.width, image.height)
        (box,), (mask,) = item["boxes"], item["masks"]
        assert box["label"] == mask["label"] == CATEGORY_NAME
        assert np.abs(np.asarray(box["xywh"]) - annotation.bbox_xywh).max() <= 1.0
        theirs = np.zeros(image.height * image.width, bool)
        theirs[mask["pixels"]] = True
        assert iou(annotation.mask(image.height, image.width), theirs.reshape(image.height, image.width)) == 1.0
        # datumaro has no skeletons: each joint is a Points labelled with its name; hidden = occluded. It keeps no
        # "outside" on an image's shapes, so an unlabelled joint is a point at its recorded place (0, 0).
        joints = {point["label"]: point for point in item["points"]}
        assert sorted(joints) == sorted(KEYPOINT_NAMES)
        for k, (x, y, visibility) in enumerate(annotation.keypoints):
            if visibility > 0:
                assert joints[KEYPOINT_NAMES[k]]["xy"] == [x, y], KEYPOINT_NAMES[k]
                assert joints[KEYPOINT_NAMES[k]]["occluded"] == (visibility == 1)


def test_our_reader_reads_the_cvat_xml_datumaro_writes(characters, sample_data_dir, tmp_path):
    venv = tool_venv("datumaro")
    coco_path, source = characters
    record = {"labels": [CATEGORY_NAME, *KEYPOINT_NAMES], "images": []}
    for image in source.iter_images():
        figures = []
        for annotation in source.annotations_for(image.id):
            mask = annotation.mask(image.height, image.width)
            figures.append({"group": int(annotation.id), "label": CATEGORY_NAME,
                            "bbox": [float(v) for v in annotation.bbox_xywh],
                            "mask_runs": [int(v) for v in mask_to_runs(mask)],
                            "joints": [{"label": name, "xy": [float(x), float(y)], "occluded": bool(v == 1),
                                        "outside": bool(v == 0)}
                                       for name, (x, y, v) in zip(KEYPOINT_NAMES, annotation.keypoints)]})
        record["images"].append({"file_name": image.file_name, "width": image.width, "height": image.height,
                                 "path": str(sample_data_dir / "characters" / image.file_name), "figures": figures})
    (tmp_path / "source.json").write_text(json.dumps(record))
    real_tools.run_in_venv(venv, TOOL_SIDE, "write-cvat", str(tmp_path / "source.json"), str(tmp_path / "written"))
    written = next((tmp_path / "written").rglob("*.xml"))
    assert main(["annotate", str(written), "--import", "cvat", "--out", str(tmp_path / "back.json")]) == 0
    back = load_coco(tmp_path / "back.json")
    worst = assert_same_figures(source, back, "datumaro's CVAT XML")
    assert worst["box_px"] <= 0.01 and worst["mask_iou"] == 1.0  # it writes coordinates with two decimals
