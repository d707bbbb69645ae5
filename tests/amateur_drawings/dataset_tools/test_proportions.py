"""Figure proportions (amateur_drawings.dataset_tools.proportions), the character-folder converter, `data compare`."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from PIL import Image

from amateur_drawings.dataset_tools.character_coco import characters_to_coco
from amateur_drawings.cli.main import main
from amateur_drawings.coco import CocoDataset, load_coco
from amateur_drawings.coco.schema import KEYPOINT_NAMES
from amateur_drawings.errors import AnnotationError
from amateur_drawings.dataset_tools.proportions import compare, keypoint_statistics, measure

K = {name: i for i, name in enumerate(KEYPOINT_NAMES)}


def _figure(points: dict[str, tuple[float, float]]) -> np.ndarray:
    keypoints = np.zeros((1, 17, 3))
    for name, xy in points.items():
        keypoints[0, K[name]] = [*xy, 2]
    return keypoints


# A figure with a 100-px torso (mid-shoulder (50, 100) to mid-hip (50, 200)); the left arm hangs straight down,
# the right arm is held out sideways and bent up at the elbow; legs straight down.
FIGURE = {
    "nose": (50, 30), "left_eye": (60, 20), "right_eye": (40, 20), "left_ear": (75, 25), "right_ear": (25, 25),
    "left_shoulder": (70, 100), "right_shoulder": (30, 100),
    "left_elbow": (70, 150), "left_wrist": (70, 200),
    "right_elbow": (-10, 100), "right_wrist": (-10, 70),
    "left_hip": (60, 200), "right_hip": (40, 200), "left_knee": (60, 260), "right_knee": (40, 260),
    "left_ankle": (60, 320), "right_ankle": (40, 330),
}


def test_keypoint_statistics_of_a_known_figure():
    values = keypoint_statistics(_figure(FIGURE), box_heights=np.array([400.0]))
    np.testing.assert_allclose(values["upper_arm"], [0.5, 0.4])  # left, right
    np.testing.assert_allclose(values["forearm"], [0.5, 0.3])
    np.testing.assert_allclose(values["thigh"], [0.6, 0.6])
    np.testing.assert_allclose(values["shin"], [0.6, 0.7])
    np.testing.assert_allclose(values["shoulder_width"], [0.4])
    np.testing.assert_allclose(values["hip_width"], [0.2])
    np.testing.assert_allclose(values["nose_to_mid_shoulder"], [0.7])
    np.testing.assert_allclose(values["head_width_ears"], [0.5])
    np.testing.assert_allclose(values["eye_distance"], [0.2])
    np.testing.assert_allclose(values["torso_over_box_height"], [0.25])
    np.testing.assert_allclose(values["elbow_angle"], [180, 90])
    np.testing.assert_allclose(values["shoulder_angle"], [0, 90])  # hanging down; held out
    np.testing.assert_allclose(values["hip_angle"], [0, 0])
    np.testing.assert_allclose(values["knee_angle"], [180, 180])
    assert values["keypoints_labelled"][0] == 17


def test_unlabelled_keypoints_are_left_out():
    points = dict(FIGURE)
    figure = _figure(points)
    figure[0, K["left_elbow"], 2] = 0  # not labelled: the left upper arm and forearm cannot be measured
    values = {k: v[np.isfinite(v)] for k, v in keypoint_statistics(figure).items()}
    np.testing.assert_allclose(values["upper_arm"], [0.4])
    np.testing.assert_allclose(values["forearm"], [0.3])
    assert values["labelled_left_elbow"].tolist() == [0.0]


def test_compare_ratios_and_tolerance():
    real = {"upper_arm": np.array([0.4, 0.5, 0.6]), "shoulder_width": np.array([1.0])}
    other = {"upper_arm": np.array([0.6, 0.6]), "shoulder_width": np.array([0.7])}
    rows = {row["key"]: row for row in compare(real, other)}
    assert rows["upper_arm"]["real_median"] == pytest.approx(0.5)
    assert rows["upper_arm"]["ratio"] == pytest.approx(1.2) and rows["upper_arm"]["within_tolerance"]
    assert rows["shoulder_width"]["ratio"] == pytest.approx(0.7) and not rows["shoulder_width"]["within_tolerance"]
    assert rows["hip_width"]["ratio"] is None and rows["hip_width"]["within_tolerance"] is None


def test_characters_to_coco(sample_data_dir):
    folders = sample_data_dir / "characters"
    coco = characters_to_coco([folders])
    dataset = CocoDataset.from_dict(coco)  # strict: a valid COCO file
    assert len(dataset) == 3 and dataset.num_annotations == 3
    assert [image["file_name"] for image in coco["images"]] == [f"char{i}/texture.png" for i in (1, 2, 3)]
    config = yaml.safe_load((folders / "char1" / "char_cfg.yaml").read_text())
    joints = {joint["name"]: joint["loc"] for joint in config["skeleton"]}
    keypoints = np.array(coco["annotations"][0]["keypoints"]).reshape(17, 3)
    for coco_name, joint in (("nose", "neck"), ("left_wrist", "left_hand"), ("right_ankle", "right_foot"),
                             ("left_shoulder", "left_shoulder"), ("right_knee", "right_knee")):
        assert keypoints[K[coco_name]].tolist() == [*joints[joint], 2], coco_name
    assert keypoints[[K[n] for n in ("left_eye", "right_eye", "left_ear", "right_ear")], 2].tolist() == [0] * 4
    assert coco["info"]["skipped_joints"]["rig_only"] == ["hip", "root", "torso"]
    mask = np.array(Image.open(folders / "char1" / "mask.png").convert("L")) > 0
    annotation = dataset.annotations_for(1)[0]
    assert annotation.area == mask.sum()
    assert np.array_equal(annotation.mask(*mask.shape), mask)
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    assert annotation.bbox_xywh.tolist() == [cols[0], rows[0], cols[-1] + 1 - cols[0], rows[-1] + 1 - rows[0]]
    # One folder alone gives the same record.
    single = characters_to_coco([folders / "char1"])
    assert single["images"][0]["file_name"] == "char1/texture.png"
    assert single["annotations"][0]["keypoints"] == coco["annotations"][0]["keypoints"]


def test_characters_with_other_skeletons(tmp_path, sample_data_dir, capsys):
    """A third arm is skipped (and said so); a joint the skeleton lacks becomes an unlabelled keypoint."""
    source = sample_data_dir / "characters" / "char2"
    folder = tmp_path / "three_arms"
    folder.mkdir()
    for name in ("texture.png", "mask.png"):
        (folder / name).write_bytes((source / name).read_bytes())
    config = yaml.safe_load((source / "char_cfg.yaml").read_text())
    skeleton = [joint for joint in config["skeleton"] if joint["name"] != "left_foot"]
    skeleton.append({"name": "left_shoulder2", "parent": "torso", "loc": [200, 150]})
    config["skeleton"] = skeleton
    (folder / "char_cfg.yaml").write_text(yaml.safe_dump(config))
    out = tmp_path / "three_arms.json"
    assert main(["data", "from-characters", str(folder), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "left_shoulder2" in printed and "three_arms: no left_foot" in printed
    coco = json.loads(out.read_text())
    keypoints = np.array(coco["annotations"][0]["keypoints"]).reshape(17, 3)
    assert keypoints[K["left_ankle"]].tolist() == [0, 0, 0] and keypoints[K["right_ankle"], 2] == 2
    assert coco["info"]["missing_joints"] == {"three_arms": ["left_foot"]}
    values = measure(load_coco(out))
    assert values["shin"].size == 1  # only the right shin can be measured


def test_characters_to_coco_errors(tmp_path):
    with pytest.raises(AnnotationError, match="not a character folder"):
        characters_to_coco([tmp_path])
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "char_cfg.yaml").write_text("width: 10\nheight: 10\nskeleton: []\n")
    with pytest.raises(AnnotationError, match=r"broken.*(missing|skeleton)"):
        characters_to_coco([broken])


@pytest.fixture(scope="module")
def small_synth(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "set"
    assert main(["synth", str(out), "--num", "4", "--seed", "3", "--no-noise", "--set",
                 "photo.image_long_side_px=192"]) == 0
    return out / "annotations.json"


def test_data_compare_cli(tmp_path, sample_data_dir, small_synth, capsys):
    out = tmp_path / "compare"
    assert main(["data", "compare", str(sample_data_dir / "characters"), str(small_synth), "--out", str(out),
                 "--other-name", "<b>synth</b>"]) == 0
    printed = capsys.readouterr().out
    assert "| upper arm / torso |" in printed and "proportions within 25%" in printed
    record = json.loads((out / "compare.json").read_text())
    rows = {row["key"]: row for row in record["statistics"]}
    assert rows["upper_arm"]["real_count"] == 6  # three characters, two arms each
    assert rows["upper_arm"]["other_count"] >= 8
    assert rows["head_width_ears"]["real_count"] == 0 and rows["head_width_ears"]["ratio"] is None
    assert rows["labelled_left_eye"]["real_median"] == 0.0
    real = measure(CocoDataset.from_dict(characters_to_coco([sample_data_dir / "characters"])))
    assert rows["thigh"]["real_median"] == pytest.approx(float(np.median(real["thigh"])))
    markdown = (out / "compare.md").read_text()
    assert "| mask area / box area |" in markdown
    page = (out / "compare.html").read_text()
    assert "<b>synth</b>" not in page and "&lt;b&gt;synth&lt;/b&gt;" in page
    png = np.array(Image.open(out / "hist_upper_arm.png"))
    assert png.ndim == 3 and png.shape[0] > 100 and (png < 250).any()


def test_data_compare_against_a_table_of_medians(tmp_path, small_synth, capsys):
    from amateur_drawings.sample_data import SAMPLE_DATA_DIR

    table = SAMPLE_DATA_DIR / "real_dataset_medians.yaml"
    out = tmp_path / "medians"
    assert main(["data", "compare", str(table), str(small_synth), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "| upper arm / torso | 0.402 (178166) |" in printed and "| nose to left shoulder / torso | 0.943" in printed
    rows = {row["key"]: row for row in json.loads((out / "compare.json").read_text())["statistics"]}
    assert rows["hip_width"]["real_median"] == 0.448 and rows["hip_width"]["ratio"] is not None
    assert rows["elbow_angle"]["real_count"] == 0  # not in the table: no median, no ratio
    bad = tmp_path / "bad.yaml"
    bad.write_text("medians: {upper_arm: 0.4, elbow: 170}\n")
    assert main(["data", "compare", str(bad), str(small_synth)]) == 1
    assert "bad.yaml: medians.elbow: not a statistic" in capsys.readouterr().err
    bad.write_text("medians: {upper_arm: .nan}\n")
    assert main(["data", "compare", str(bad), str(small_synth)]) == 1
    assert "medians.upper_arm: expected a finite number" in capsys.readouterr().err


def test_data_compare_page_in_headless_chromium(tmp_path, sample_data_dir, small_synth, browser_page):
    out = tmp_path / "compare"
    assert main(["data", "compare", str(sample_data_dir / "characters"), str(small_synth), "--out", str(out)]) == 0
    page = browser_page
    page.goto((out / "compare.html").as_uri())
    assert page.locator("tr").count() > 20
    images = page.locator("img")
    assert images.count() >= 15
    assert all(images.nth(i).evaluate("img => img.complete && img.naturalWidth > 0") for i in range(images.count()))
    assert page.errors == []


def test_data_from_characters_cli(tmp_path, sample_data_dir, capsys):
    out = tmp_path / "real.json"
    assert main(["data", "from-characters", str(sample_data_dir / "characters"), "--out", str(out)]) == 0
    assert "skipped joints" in capsys.readouterr().out
    assert len(load_coco(out)) == 3


def test_data_from_characters_offers_the_photo_setting(tmp_path, sample_data_dir, capsys):
    """``--image photo``: the reference tool's image.png, the mask and joints placed by bounding_box.yaml."""
    import shutil

    from amateur_drawings.animate.character import load_character
    from character_photos import add_photo

    folder = tmp_path / "characters" / "char1"
    shutil.copytree(sample_data_dir / "characters" / "char1", folder)
    texture_setting = tmp_path / "texture.json"
    assert main(["data", "from-characters", str(folder.parent), "--out", str(texture_setting)]) == 0
    assert main(["data", "from-characters", str(folder.parent), "--image", "photo", "--out", str(tmp_path / "x.json")]
                ) == 1
    assert "char1: no image.png: the photo setting needs image.png and bounding_box.yaml" in capsys.readouterr().err
    width, height = add_photo(folder, left=70, top=100)
    character = load_character(folder)
    out = tmp_path / "photo.json"
    assert main(["data", "from-characters", str(folder.parent), "--image", "photo", "--out", str(out)]) == 0
    texture, placed = load_coco(texture_setting), load_coco(out)
    image = placed.image(1)
    assert (image.file_name, image.width, image.height) == ("char1/image.png", width + 200, height + 150)
    assert placed.info["setting"] == "photo" and placed.info["ground_truth"]["mask_made_by"] == "image processing"
    before, after = texture.annotations_for(1)[0], placed.annotations_for(1)[0]
    np.testing.assert_allclose(after.bbox_xywh, before.bbox_xywh + np.array([70, 100, 0, 0]))
    assert np.array_equal(after.mask(image.height, image.width)[100:100 + height, 70:70 + width], character.mask)
    assert after.mask(image.height, image.width).sum() == character.mask.sum()
    labelled = before.keypoints[:, 2] > 0
    np.testing.assert_allclose(after.keypoints[labelled, :2], before.keypoints[labelled, :2] + [70, 100])
    assert np.array_equal(after.keypoints[~labelled], before.keypoints[~labelled])


def test_data_compare_errors_name_the_file(tmp_path, sample_data_dir, tiny_coco_dict, write_coco, capsys):
    characters = str(sample_data_dir / "characters")
    not_coco = tmp_path / "notes.json"
    not_coco.write_text('["not", "coco"]')
    assert main(["data", "compare", characters, str(not_coco)]) == 1
    assert str(not_coco) in capsys.readouterr().err
    coco = tiny_coco_dict()
    for annotation in coco["annotations"]:
        annotation.pop("keypoints", None)
        annotation.pop("num_keypoints", None)
    no_keypoints = write_coco(coco, name="boxes_only.json")
    assert main(["data", "compare", str(no_keypoints), characters]) == 1
    err = capsys.readouterr().err
    assert str(no_keypoints) in err and "keypoints" in err and err.count("\n") == 1
    assert main(["data", "compare", characters, str(tmp_path / "missing.json")]) == 1
    assert "missing.json" in capsys.readouterr().err
