"""Defects 3 and 7a of issue 13: image paths stay inside the images folder, and `data validate --images` decodes.

``file_name`` values that are absolute or climb out with ``..`` are validation problems named with their record,
and no command opens them; ``AMATEUR_DRAWINGS_ALLOW_OUTSIDE_IMAGE_PATHS=1`` is the explicit opt-in."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from amateur_drawings.images import load as images_module
from amateur_drawings.cli.main import main
from amateur_drawings.errors import ImageLoadError
from amateur_drawings.images.load import OUTSIDE_PATHS_ENV, image_path


@pytest.fixture
def opened(monkeypatch) -> list[Path]:
    """Every path the one image loader opens (pixels or header)."""
    paths: list[Path] = []
    original = images_module._open

    def spy(path):
        paths.append(Path(path))
        return original(path)

    monkeypatch.setattr(images_module, "_open", spy)
    return paths


@pytest.fixture
def escaping_dataset(tmp_path, tiny_coco_dict) -> dict:
    """The tiny 3-image dataset, its images on disk, and three more records pointing outside the folder at a real
    image (``../outside.png`` and its absolute path) and at ``/etc/passwd``."""
    coco = tiny_coco_dict()
    images_dir = tmp_path / "dataset" / "images"
    images_dir.mkdir(parents=True)
    for image in coco["images"]:
        cv2.imwrite(str(images_dir / image["file_name"]), np.full((image["height"], image["width"], 3), 200, np.uint8))
    outside = tmp_path / "dataset" / "outside.png"
    cv2.imwrite(str(outside), np.zeros((50, 40, 3), np.uint8))
    bad_names = ["../outside.png", str(outside), "/etc/passwd"]
    for number, name in enumerate(bad_names):
        coco["images"].append({"id": 100 + number, "file_name": name, "width": 40, "height": 50})
    annotations = tmp_path / "dataset" / "annotations.json"
    annotations.write_text(json.dumps(coco))
    return {"annotations": annotations, "images_dir": images_dir, "bad_names": bad_names, "outside": outside}


def _assert_inside(opened: list[Path], images_dir: Path) -> None:
    outside = [p for p in opened if not p.resolve().is_relative_to(images_dir.resolve())]
    assert outside == [], f"opened outside the images folder: {outside}"


def test_validate_names_each_escaping_record_and_opens_none(escaping_dataset, opened, capsys, tmp_path):
    report = tmp_path / "report.json"
    assert main(["data", "validate", str(escaping_dataset["annotations"]), "--images",
                 str(escaping_dataset["images_dir"]), "--report", str(report)]) == 1
    out = capsys.readouterr().out
    for number, name in enumerate(escaping_dataset["bad_names"]):
        assert f"id {100 + number}" in out and repr(name) in out, out
    assert "absolute path" in out and "'..'" in out
    problems = json.loads(report.read_text())["problems"]
    assert {(p["field"], p["record_id"]) for p in problems} == {("file_name", 100), ("file_name", 101),
                                                                ("file_name", 102)}
    assert "root:" not in report.read_text()
    _assert_inside(opened, escaping_dataset["images_dir"])


def test_lenient_validate_show_and_review_never_open_an_outside_file(escaping_dataset, opened, capsys, tmp_path):
    annotations, images_dir = str(escaping_dataset["annotations"]), str(escaping_dataset["images_dir"])
    report = tmp_path / "report.json"
    assert main(["data", "validate", annotations, "--images", images_dir, "--lenient", "--report", str(report)]) == 0
    data = json.loads(report.read_text())
    assert data["image_files"]["summary"]["ok"] == 3 and len(data["skipped"]) == 3
    assert "root:" not in report.read_text()
    assert main(["data", "show", annotations, "--images", images_dir, "--out", str(tmp_path / "show.png"),
                 "--ids", "1,2,3"]) == 0
    assert main(["data", "review", annotations, "--images", images_dir, "--out", str(tmp_path / "r")]) == 1
    assert "file_name" in capsys.readouterr().err
    _assert_inside(opened, escaping_dataset["images_dir"])


def test_the_loaders_refuse_an_escaping_name_before_opening(tmp_path, opened):
    from filtering.items import Item, load_crop

    for name in ("../x.png", "a/../../x.png", "/etc/passwd", "C:\\x.png", "..\\..\\x.png"):
        with pytest.raises(ImageLoadError, match="inside the images folder"):
            image_path(tmp_path, name)
        with pytest.raises(ImageLoadError, match=OUTSIDE_PATHS_ENV):
            load_crop(tmp_path, Item(0, name))
    assert image_path(tmp_path, "sub/../a.png") == tmp_path / "sub/../a.png"
    assert opened == []


def test_the_opt_in_allows_a_dataset_with_absolute_paths(escaping_dataset, monkeypatch, capsys, tmp_path):
    coco = json.loads(escaping_dataset["annotations"].read_text())
    coco["images"] = [image for image in coco["images"] if image["id"] == 101]  # the absolute path of a real image
    coco["annotations"] = []
    annotations = tmp_path / "absolute.json"
    annotations.write_text(json.dumps(coco))
    assert main(["data", "validate", str(annotations), "--images", str(escaping_dataset["images_dir"]),
                 "--report", str(tmp_path / "r.json")]) == 1
    monkeypatch.setenv(OUTSIDE_PATHS_ENV, "1")
    assert main(["data", "validate", str(annotations), "--images", str(escaping_dataset["images_dir"]),
                 "--report", str(tmp_path / "r.json")]) == 0
    assert "ok 1" in capsys.readouterr().out


def test_validate_images_decodes_and_finds_a_corrupt_body(tmp_path, tiny_coco_dict, capsys):
    coco = tiny_coco_dict()
    images_dir = tmp_path / "images"
    images_dir.mkdir()
    rng = np.random.default_rng(0)
    for image in coco["images"]:
        pixels = rng.integers(0, 256, (image["height"], image["width"], 3), dtype=np.uint8)
        ok, encoded = cv2.imencode(".jpg", pixels)  # JPEG bytes under a .png name: the format comes from the bytes
        (images_dir / image["file_name"]).write_bytes(encoded.tobytes())
    damaged = images_dir / coco["images"][0]["file_name"]
    data = damaged.read_bytes()
    middle = len(data) // 2
    damaged.write_bytes(data[:middle] + b"\xff" * 400 + data[middle + 400:])  # header intact, body corrupt
    truncated = images_dir / coco["images"][1]["file_name"]
    truncated.write_bytes(truncated.read_bytes()[: len(truncated.read_bytes()) // 2])
    annotations = tmp_path / "annotations.json"
    annotations.write_text(json.dumps(coco))
    assert main(["data", "validate", str(annotations), "--images", str(images_dir),
                 "--report", str(tmp_path / "r.json")]) == 1
    out = capsys.readouterr().out
    assert "ok 1" in out and "unreadable 2" in out
    assert f"id {coco['images'][0]['id']}" in out and "corrupt or truncated" in out
    # Headers alone (the faster opt-out) cannot see either damage: that is what decoding is for.
    assert main(["data", "validate", str(annotations), "--images", str(images_dir), "--header-only",
                 "--report", str(tmp_path / "r.json")]) == 0
    assert "ok 3" in capsys.readouterr().out


def test_eval_review_of_a_crafted_evaluation_folder_opens_nothing_outside(tmp_path, opened):
    """A shared evaluation folder whose records name files outside the images folder: grey tiles, no reads."""
    from amateur_drawings.synth import SynthConfig, write_dataset
    from eval.review import write_review_page
    from eval.success.run import evaluate_run

    annotations = write_dataset(tmp_path / "data", 2, seed=4, config=SynthConfig.model_validate(
        {"photo": {"image_long_side_px": 64}}), noisy=False, progress=False)
    images_dir = tmp_path / "data" / "images"
    evaluate_run(tmp_path / "eval", annotations, images_dir, detector="gt-mask28", pose="gt")
    records_path = tmp_path / "eval" / "records.jsonl"
    records = [json.loads(line) for line in records_path.read_text().splitlines()]
    outside = tmp_path / "outside.png"
    cv2.imwrite(str(outside), np.zeros((64, 64, 3), np.uint8))
    for record, name in zip(records, ("../outside.png", str(outside))):
        record["file_name"] = name
    records_path.write_text("".join(json.dumps(r) + "\n" for r in records))
    opened.clear()
    page = write_review_page(tmp_path / "eval", tmp_path / "review.html", size_px=32)
    assert page.is_file()
    _assert_inside(opened, images_dir)
