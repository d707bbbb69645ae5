"""The editor's server and sources without a browser: bad input gets clear errors and loses nothing, stale saves
are refused, paths stay in the images folder, every request needs the token, edits are counted."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import urllib.error
import urllib.request

import numpy as np
import pytest
from PIL import Image

from amateur_drawings.annotate import (AnnotateError, CharacterSource, CocoSource, EditorServer, StaleSaveError,
                                      open_source)
from amateur_drawings.annotate.records import mask_to_runs, runs_to_mask
from amateur_drawings.cli.main import main
from amateur_drawings.errors import AnnotationError
from amateur_drawings.dataset_tools.stats import dataset_stats, stats_markdown
from amateur_drawings.coco import load_coco


def figures_as_loaded(source, key):
    item = source.item(key)
    return item, [{"id": f["id"], "bbox": f["bbox"], "mask": f["mask"], "keypoints": f["keypoints"]}
                  for f in item["figures"]]


def request(server, path, body=None, token=True, host=None):
    headers = {"Content-Type": "application/json"}
    if token:
        headers["X-Annotate-Token"] = server.token
    if host:
        headers["Host"] = host
    data = None if body is None else json.dumps(body).encode()
    url = f"http://127.0.0.1:{server.port}{path}"
    try:
        with urllib.request.urlopen(urllib.request.Request(url, data=data, headers=headers), timeout=30) as response:
            return response.status, response.read()
    except urllib.error.HTTPError as error:
        return error.code, error.read()


def test_runs_round_trip():
    rng = np.random.default_rng(0)
    for mask in (rng.random((7, 9)) > 0.5, np.ones((3, 4), bool), np.zeros((2, 2), bool)):
        runs = mask_to_runs(mask)
        assert np.array_equal(runs_to_mask(runs, *mask.shape, "t"), mask)
    with pytest.raises(AnnotateError, match="cover 5 pixels"):
        runs_to_mask([2, 3], 2, 2, "t")


def test_bad_input_is_named(synth_dir, tmp_path):
    not_coco = tmp_path / "list.json"
    not_coco.write_text("[1, 2]")
    with pytest.raises(AnnotationError, match="list.json: invalid JSON: expected '{'"):
        open_source(not_coco, synth_dir / "images", tmp_path / "out.json")
    with pytest.raises(AnnotateError, match="needs --images DIR"):
        open_source(synth_dir / "annotations.json")
    with pytest.raises(AnnotateError, match="never written"):
        open_source(synth_dir / "annotations.json", synth_dir / "images", synth_dir / "annotations.json")
    with pytest.raises(AnnotateError, match="images folder not found"):
        open_source(synth_dir / "annotations.json", tmp_path / "nowhere", tmp_path / "out.json")
    with pytest.raises(AnnotateError, match="none of the 3 images"):
        open_source(synth_dir / "annotations.json", tmp_path, tmp_path / "out.json")
    with pytest.raises(AnnotateError, match="no image with id 99"):
        open_source(synth_dir / "annotations.json", synth_dir / "images", tmp_path / "out.json", [1, 99])
    (tmp_path / "folder").mkdir()
    with pytest.raises(AnnotateError, match="no char_cfg.yaml, so not a character folder"):
        open_source(tmp_path / "folder")
    assert not (tmp_path / "out.json").exists()


def test_ids_choose_and_order_the_images(synth_dir, tmp_path):
    source = open_source(synth_dir / "annotations.json", synth_dir / "images", tmp_path / "out.json", [3, 1])
    assert [item["key"] for item in source.items()] == ["3", "1"]
    with pytest.raises(AnnotateError, match="not one of this session's images"):
        source.item("2")


def test_a_missing_image_is_shown_and_cannot_be_saved(synth_dir, tmp_path):
    images = tmp_path / "images"
    shutil.copytree(synth_dir / "images", images)
    coco = json.loads((synth_dir / "annotations.json").read_text())
    (images / coco["images"][1]["file_name"]).unlink()
    source = CocoSource(synth_dir / "annotations.json", images, tmp_path / "out.json")
    key = str(coco["images"][1]["id"])
    assert [i["missing"] for i in source.items()] == [False, True, False]
    item, figures = figures_as_loaded(source, key)
    assert "image file not found" in item["error"]
    with pytest.raises(AnnotateError, match="image file not found .* so it cannot be saved"):
        source.save(key, 0, figures)
    assert not (tmp_path / "out.json").exists()
    item, figures = figures_as_loaded(source, str(coco["images"][0]["id"]))
    assert source.save(item["key"], 0, figures)["revision"] == 1  # the others still work


def test_stale_saves_are_refused_and_nothing_is_lost(synth_dir, tmp_path):
    out = tmp_path / "out.json"
    source = CocoSource(synth_dir / "annotations.json", synth_dir / "images", out)
    item, figures = figures_as_loaded(source, source.items()[0]["key"])
    figures[0]["bbox"] = [figures[0]["bbox"][0] + 1] + figures[0]["bbox"][1:]
    assert source.save(item["key"], 0, figures)["revision"] == 1
    written = out.read_bytes()
    figures[0]["bbox"][1] += 1
    with pytest.raises(StaleSaveError, match="saved by another page .* revision 1, this page loaded revision 0"):
        source.save(item["key"], 0, figures)
    assert out.read_bytes() == written
    out.write_text(out.read_text().replace(' ', ' ') + "\n")  # another program rewrote it
    with pytest.raises(StaleSaveError, match="changed on disk since this editor read it"):
        source.save(item["key"], 1, figures)
    # A new session resumes from the corrections; the record still compares with the source.
    resumed = CocoSource(synth_dir / "annotations.json", synth_dir / "images", out)
    item, again = figures_as_loaded(resumed, item["key"])
    assert again[0]["bbox"] == figures[0]["bbox"][:1] + [figures[0]["bbox"][1] - 1] + figures[0]["bbox"][2:]
    assert item["figures"][0]["edits"] == {"bbox": True, "mask": False, "keypoints": False}
    original = json.loads((synth_dir / "annotations.json").read_text())["annotations"][0]["bbox"]
    again[0]["bbox"] = original  # undone by hand: no longer counted as edited
    resumed.save(item["key"], 0, again)
    assert json.loads(out.read_text())["annotations"][0]["edits"]["bbox"] is False


def test_saves_are_checked(synth_dir, tmp_path):
    source = CocoSource(synth_dir / "annotations.json", synth_dir / "images", tmp_path / "out.json")
    item, figures = figures_as_loaded(source, source.items()[0]["key"])
    for change, message in ((lambda f: f.update(bbox=[0, 0, 0, 5]), "at least 1x1"),
                            (lambda f: f.update(bbox=[-5, 0, 10, 10]), "leaves the"),
                            (lambda f: f.update(mask=[1, 2]), "mask runs cover 3 pixels"),
                            (lambda f: f.update(mask=[item["width"] * item["height"]]), "the mask is empty"),
                            (lambda f: f["keypoints"][0].__setitem__(2, 5), "visibility must be 0, 1 or 2"),
                            (lambda f: f.update(keypoints=[[0, 0, 0]]), "expected 17 joints")):
        broken = json.loads(json.dumps(figures))
        change(broken[0])
        with pytest.raises(AnnotateError, match=message):
            source.save(item["key"], 0, broken)
    with pytest.raises(AnnotateError, match="must hold annotations"):
        source.save(item["key"], 0, [])
    assert not (tmp_path / "out.json").exists()


def test_segmentation_inside_a_box(synth_dir, tmp_path):
    source = CocoSource(synth_dir / "annotations.json", synth_dir / "images", tmp_path / "out.json")
    item = source.item(source.items()[0]["key"])
    box = item["figures"][0]["bbox"]
    mask = runs_to_mask(source.segment(item["key"], box), item["height"], item["width"], "t")
    ys, xs = np.nonzero(mask)
    assert mask.sum() > 100
    assert xs.min() >= int(box[0]) and xs.max() <= box[0] + box[2] and ys.min() >= int(box[1])


def test_image_paths_stay_in_the_images_folder(synth_dir, tmp_path, monkeypatch):
    """The COCO reader refuses ``..`` in file names unless told otherwise; the editor refuses to serve anything
    outside the images folder either way, symbolic links included."""
    monkeypatch.setenv("AMATEUR_DRAWINGS_ALLOW_OUTSIDE_IMAGE_PATHS", "1")
    coco = json.loads((synth_dir / "annotations.json").read_text())
    images = tmp_path / "images"
    shutil.copytree(synth_dir / "images", images)
    shutil.copy(images / coco["images"][0]["file_name"], tmp_path / "secret.jpg")
    coco["images"][0]["file_name"] = "../secret.jpg"
    (images / coco["images"][1]["file_name"]).unlink()
    (images / coco["images"][1]["file_name"]).symlink_to(tmp_path / "secret.jpg")
    path = tmp_path / "escape.json"
    path.write_text(json.dumps(coco))
    source = CocoSource(path, images, tmp_path / "out.json")
    assert "leaves the images folder" in source.item(str(coco["images"][0]["id"]))["error"]
    with pytest.raises(AnnotateError, match=r"'\.\./secret\.jpg' leaves the images folder"):
        source.image_bytes(str(coco["images"][0]["id"]))
    with pytest.raises(AnnotateError, match="leaves the images folder"):
        source.image_bytes(str(coco["images"][1]["id"]))
    assert source.image_bytes(str(coco["images"][2]["id"]))[1] == "image/jpeg"


def test_every_request_needs_the_token_and_localhost(synth_dir, tmp_path):
    source = CocoSource(synth_dir / "annotations.json", synth_dir / "images", tmp_path / "out.json")
    with EditorServer(source) as server:
        assert request(server, "/api/items", token=False)[0] == 403
        assert request(server, "/?token=wrong", token=False)[0] == 403
        assert request(server, "/api/items", host=f"evil.example:{server.port}")[0] == 403
        status, body = request(server, "/api/items")
        assert status == 200 and len(json.loads(body)["items"]) == 3
        status, body = request(server, f"/?token={server.token}", token=False)
        assert status == 200 and b"Content-Security-Policy" in body and server.token.encode() in body
        key = json.loads(request(server, "/api/items")[1])["items"][0]["key"]
        status, body = request(server, f"/api/image?key={key}")
        assert status == 200 and body[:2] == b"\xff\xd8"
        assert request(server, "/api/image?key=../../etc/passwd")[0] == 422
        item = json.loads(request(server, f"/api/item?key={key}")[1])
        figures = [{"id": f["id"], "bbox": f["bbox"], "mask": f["mask"], "keypoints": f["keypoints"]}
                   for f in item["figures"]]
        assert request(server, "/api/save", {"key": key, "revision": 0, "figures": figures})[0] == 200
        status, body = request(server, "/api/save", {"key": key, "revision": 0, "figures": figures})
        assert status == 409 and "reload the image" in json.loads(body)["error"]


def test_page_escapes_the_title(synth_dir, tmp_path):
    from amateur_drawings.annotate.server import render_page

    html = render_page("tok", "nonce", "</script><img src=x onerror=alert(1)>").decode()
    assert "</script><img" not in html and "\\u003c/script\\u003e\\u003cimg" in html
    assert "innerHTML" not in html


def test_character_folder_checks_and_backup(sample_data_dir, tmp_path):
    folder = tmp_path / "char2"
    shutil.copytree(sample_data_dir / "characters" / "char2", folder)
    source = CharacterSource(folder)
    item, figures = figures_as_loaded(source, "character")
    with pytest.raises(AnnotateError, match="the mask is empty inside the box"):
        source.save("character", 0, [dict(figures[0], mask=[item["width"] * item["height"]])])
    with pytest.raises(AnnotateError, match="no item 'x'"):
        source.item("x")
    assert not (folder / "annotate_backup").exists()
    segmented = runs_to_mask(source.segment("character", [10, 10, item["width"] - 20, item["height"] - 20]),
                             item["height"], item["width"], "t")
    assert segmented.sum() > 0.5 * runs_to_mask(figures[0]["mask"], item["height"], item["width"], "t").sum()
    figures[0]["keypoints"][3][0] += 4
    result = source.save("character", 0, figures)
    assert result["edits"]["0"] == {"bbox": False, "mask": False, "keypoints": True}
    assert sorted(p.name for p in (folder / "annotate_backup").iterdir()) == ["char_cfg.yaml", "mask.png",
                                                                             "texture.png"]
    assert (folder / "annotate_backup" / "mask.png").read_bytes() == \
        (sample_data_dir / "characters" / "char2" / "mask.png").read_bytes()
    Image.fromarray(np.zeros((4, 4), np.uint8)).save(folder / "mask.png")  # another program changed it
    with pytest.raises(StaleSaveError, match="changed on disk"):
        source.save("character", 1, figures)
    with pytest.raises(AnnotateError, match="shipped with the toolkit; copy it first"):
        CharacterSource(sample_data_dir / "characters" / "char2")
    with pytest.raises(AnnotateError, match="character folder is edited in place"):
        open_source(folder, out_path=tmp_path / "x.json")


def test_edit_counts_reach_data_stats(synth_dir, tmp_path, capsys):
    out = tmp_path / "out.json"
    source = CocoSource(synth_dir / "annotations.json", synth_dir / "images", out)
    for number, entry in enumerate(source.items()[:2]):
        item, figures = figures_as_loaded(source, entry["key"])
        if number == 0:
            figures[0]["keypoints"][5][0] += 2
        source.save(item["key"], 0, figures)
    stats = dataset_stats(load_coco(out))
    reviewed = sum(len(source.item(e["key"])["figures"]) for e in source.items()[:2])
    assert stats["edited"]["edits"] == {"reviewed": reviewed, "bbox": 0, "mask": 0, "keypoints": 1, "any": 1}
    assert f"corrected in `annotate`: {reviewed} annotations, changed: bbox 0 (0%)" in stats_markdown(stats)
    assert main(["data", "stats", str(out)]) == 0
    assert "keypoints 1" in capsys.readouterr().out


def test_the_command_serves_the_editor_and_names_bad_input(sample_data_dir, tmp_path, capsys):
    folder = tmp_path / "char3"
    shutil.copytree(sample_data_dir / "characters" / "char3", folder)
    process = subprocess.Popen([sys.executable, "-m", "amateur_drawings.cli.main", "annotate", str(folder),
                                "--no-browser"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        line = process.stdout.readline()
        url = line.rsplit(" at ", 1)[1].strip()
        assert url.startswith("http://127.0.0.1:") and "token=" in url
        with urllib.request.urlopen(url, timeout=30) as response:
            assert response.status == 200 and b"amateur-drawings annotate" in response.read()
    finally:
        process.terminate()
        process.wait(timeout=30)
    (tmp_path / "empty").mkdir()
    assert main(["annotate", str(tmp_path / "empty")]) == 1
    assert "no char_cfg.yaml, so not a character folder" in capsys.readouterr().err


def test_the_editor_imports_no_torch():
    code = ("import sys, amateur_drawings.annotate, amateur_drawings.annotate.labelstudio, "
            "amateur_drawings.annotate.cvat, amateur_drawings.cli.annotate; "
            "print('torch' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() \
        == "False"


def test_saves_write_what_the_coco_writer_writes(tiny_coco_dict, write_coco, tmp_path):
    """The editor keeps each record's JSON between saves; its file is byte for byte the project writer's, for
    unicode names, RLE and crowd records and extra keys too, and so is the second save's."""
    from amateur_drawings.coco import save_coco

    source = write_coco(tiny_coco_dict())
    images = tmp_path / "images"
    images.mkdir()
    for image in tiny_coco_dict()["images"]:
        Image.new("RGB", (image["width"], image["height"]), "white").save(images / image["file_name"], format="PNG")
    out = tmp_path / "fixed.json"
    editor = CocoSource(source, images, out)
    for key, shift in (("3", 1.5), ("2", 2), ("3", 1)):
        item, figures = figures_as_loaded(editor, key)
        figures[0]["bbox"][0] += shift
        editor.save(key, item["revision"], figures)
        save_coco(load_coco(out), tmp_path / "reference.json")
        assert out.read_bytes() == (tmp_path / "reference.json").read_bytes()
    written = load_coco(out)
    assert written.annotations_for(3)[0].bbox_xywh[0] == 20 + 2.5
    assert written.annotations_for(2)[0].extra["annotator"] == "rater_7"
