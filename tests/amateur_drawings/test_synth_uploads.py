import json

import pytest

from amateur_drawings.errors import ImageLoadError
from amateur_drawings.images.load import load_image
from amateur_drawings.synth.uploads import (DUPLICATE_TRANSFORMS, OUT_OF_DOMAIN_KINDS, RIGHT_ANGLE_TRANSFORMS, load_truth, plan_stream,
                                            stream_mix)
from tiny_curation import write_tiny_stream


@pytest.fixture(scope="module")
def tiny_stream(tmp_path_factory):
    """24 uploads at 64 px, 2 of them truncated (the curation tests' stream, written here)."""
    return write_tiny_stream(tmp_path_factory.mktemp("stream"), 24, num_unreadable=2)


def test_plan_has_the_requested_mix_and_consistent_duplicate_groups():
    records = plan_stream(200, seed=0, out_of_domain_fraction=0.25, near_duplicate_fraction=0.15, num_unreadable=3)
    kinds = [r["kind"] for r in records]
    assert kinds.count("unreadable") == 3
    assert sum(k in OUT_OF_DOMAIN_KINDS for k in kinds) == round(197 * 0.25)
    assert kinds.count("near_duplicate") == round(197 * 0.15)
    originals = {r["drawing_index"] for r in records if r["kind"] == "drawing"}
    for record in records:
        if record["kind"] == "near_duplicate":
            assert record["drawing_index"] in originals and record["duplicate_group"] == record["drawing"]
            assert record["transform"] in DUPLICATE_TRANSFORMS
        assert record["in_domain"] == (record["kind"] in ("drawing", "near_duplicate"))
    assert plan_stream(200, seed=0) == plan_stream(200, seed=0) != plan_stream(200, seed=1)


def test_written_stream_matches_its_truth(tiny_stream):
    truth = load_truth(tiny_stream)
    assert len(truth) == 24
    for file_name, record in truth.items():
        if record["kind"] == "unreadable":
            with pytest.raises(ImageLoadError):
                load_image(tiny_stream / file_name)
        else:
            assert load_image(tiny_stream / file_name).ndim == 3


def test_each_file_is_what_its_record_renders_alone(tiny_stream):
    """The writer renders a drawing once for its original and all its re-uploads: every file is still the bytes its
    record gives rendered alone (the re-uploads took nothing from one another)."""
    from amateur_drawings.synth import SynthConfig
    from amateur_drawings.synth.uploads import render_record

    config = SynthConfig.model_validate({"photo": {"image_long_side_px": 64}})
    records = list(load_truth(tiny_stream).values())
    assert any(r["kind"] == "near_duplicate" and r["transform"] != "exact" for r in records)
    for record in records:
        data, entry = render_record(record, 3, config)
        assert (tiny_stream / record["file_name"]).read_bytes() == data
        sidecar = (tiny_stream / record["file_name"]).with_suffix(".box.json")
        assert json.loads(sidecar.read_text()) == entry


def test_stream_has_one_uploader_box_per_image_inside_it(tiny_stream):
    from amateur_drawings.coco import load_coco

    dataset = load_coco(tiny_stream / "annotations.json")
    assert len(dataset) == 24 and dataset.num_annotations == 24
    truth = load_truth(tiny_stream)
    for image in dataset.iter_images():
        (annotation,) = dataset.annotations_for(image.id)
        x, y, w, h = annotation.bbox_xywh
        assert w > 2 and h > 2 and x >= 0 and y >= 0 and x + w <= image.width + 1e-6 and y + h <= image.height + 1e-6
        if truth[image.file_name]["kind"] != "unreadable":
            assert load_image(tiny_stream / image.file_name).shape[:2] == (image.height, image.width)


def test_rephotograph_maps_the_figure_box_with_its_homography():
    import numpy as np

    from amateur_drawings.synth.uploads.reupload import box_through, rephotograph

    image = np.full((120, 90, 3), 255, np.uint8)
    image[40:80, 30:60] = 0  # a dark "figure"
    new, homography = rephotograph(np.random.default_rng(0), image, strength=0.5)
    x, y, w, h = box_through(homography, np.array([30.0, 40.0, 30.0, 40.0]), new.shape[1], new.shape[0])
    inside = new[int(y) + 3:int(y + h) - 3, int(x) + 3:int(x + w) - 3].mean()
    assert inside < 90 < new.mean()  # the mapped box lands on the dark patch


def test_plan_holds_every_kind_and_transform_and_real_drawings_with_their_reuploads(sample_data_dir):
    mix = stream_mix("held_out", characters_dir=str(sample_data_dir / "characters"))
    records = plan_stream(300, seed=5, mix=mix)
    kinds = {r["kind"] for r in records}
    assert set(OUT_OF_DOMAIN_KINDS) <= kinds and "real_drawing" in kinds
    # every transform but the right-angle turns, which no profile's mix holds (they are the real folder's)
    assert {r["transform"] for r in records if r["kind"] == "near_duplicate"} == \
        set(DUPLICATE_TRANSFORMS) - set(RIGHT_ANGLE_TRANSFORMS)
    real = [r for r in records if r["kind"] == "real_drawing"]
    assert sorted(r["character"] for r in real) == ["char1", "char2", "char3"]
    groups = {r["duplicate_group"] for r in records if r["kind"] == "near_duplicate"}
    assert any(g.startswith("real/") for g in groups)  # a favourite real drawing is uploaded again


def test_load_truth_reads_the_named_file_not_truth_json_beside_it(tiny_stream, tmp_path):
    import json
    import shutil

    from amateur_drawings.errors import ConfigError

    renamed = tmp_path / "my_truth.json"
    shutil.copy(tiny_stream / "truth.json", renamed)
    (tmp_path / "truth.json").write_text(json.dumps({"images": []}))  # a decoy of the old bug
    assert load_truth(renamed) == load_truth(tiny_stream)
    with pytest.raises(ConfigError, match="no upload-stream truth file"):
        load_truth(tmp_path / "missing.json")


def test_every_reupload_transform_keeps_the_figure_inside_the_uploader_box(sample_data_dir):
    import numpy as np

    from amateur_drawings.synth import SynthConfig
    from amateur_drawings.synth.uploads import character_textures, render_record

    config = SynthConfig.model_validate({"photo": {"image_long_side_px": 96}})
    textures = {p.parent.name: p for p in character_textures(sample_data_dir / "characters")}
    for transform in DUPLICATE_TRANSFORMS:
        record = {"kind": "near_duplicate", "variant": 1, "drawing_index": None, "character": "char1",
                  "transform": transform}
        data, entry = render_record(record, 0, config, textures)
        x, y, w, h = entry["bbox_xywh"]
        assert w > 0.3 * entry["width"] and h > 0.3 * entry["height"], transform  # the figure fills the photo
    original, _ = render_record({**record, "kind": "real_drawing", "transform": None}, 0, config, textures)
    exact, _ = render_record({**record, "transform": "exact", "variant": 7}, 0, config, textures)
    assert original == exact and np.frombuffer(original, np.uint8).size > 400


def test_filter_stream_cli_takes_profile_and_real_characters(tmp_path, sample_data_dir):
    from amateur_drawings.cli.main import main

    out = tmp_path / "held"
    assert main(["filter", "stream", str(out), "--num", "40", "--seed", "5", "--long-side-px", "64",
                 "--profile", "held_out", "--characters", str(sample_data_dir / "characters")]) == 0
    truth = json.loads((out / "truth.json").read_text())
    assert truth["mix"]["near_duplicate_fraction"] == 0.24  # the held_out profile's, not the default 0.15
    assert truth["mix"]["characters_dir"] == str(sample_data_dir / "characters")
    assert any(r["character"] is not None for r in truth["images"])
    assert main(["filter", "stream", str(tmp_path / "x"), "--num", "5", "--profile", "nope"]) != 0


def test_a_bad_stream_share_is_a_config_error_naming_the_field():
    from amateur_drawings.errors import ConfigError

    with pytest.raises(ConfigError, match="near_duplicate_fraction"):
        stream_mix("held_out", near_duplicate_fraction=1.5)


def test_right_angle_copies_carry_their_box_and_the_real_folder_is_what_its_truth_says(tmp_path):
    import numpy as np

    from amateur_drawings.synth.uploads import reupload
    from amateur_drawings.synth.uploads.real_folder import write_real_folder
    from amateur_drawings.synth.uploads.reupload import box_through

    image = np.full((120, 90, 3), 255, np.uint8)
    image[10:30, 60:80] = 0  # a dark patch near the top right
    for transform in RIGHT_ANGLE_TRANSFORMS:
        turned, homography = reupload(np.random.default_rng(0), image, transform)
        quarter_turns = int(transform.rpartition("_")[2]) // 90
        assert turned.shape[:2] == (image.shape[:2] if quarter_turns == 2 else image.shape[1::-1])
        x, y, w, h = box_through(homography, np.array([60.0, 10.0, 20.0, 20.0]), turned.shape[1], turned.shape[0])
        assert turned[int(y) + 3:int(y + h) - 3, int(x) + 3:int(x + w) - 3].mean() < 60 < turned.mean()
    truth_file = write_real_folder(tmp_path, copies=("rotate_90", "crop"), num_synthetic=1, out_of_domain_per_kind=1,
                                   long_side_px=96)
    truth = json.loads(truth_file.read_text())
    records = truth["images"]
    # 3 real drawings and 1 synthetic, 2 copies of each, char1's 2 edited copies, 11 out-of-domain images
    assert truth["num_images"] == len(records) == 4 * 3 + 2 + 11
    assert sum(r["kind"] == "real_drawing" for r in records) == 3 and truth["transforms"]["edited"] == 2
    assert {r["drawing"] for r in records if r["transform"] == "edited"} == {"real/char1"}
    coco = json.loads((tmp_path / "annotations.json").read_text())
    for record, entry in zip(records, coco["images"]):
        assert entry["file_name"] == record["file_name"]
        assert load_image(tmp_path / record["file_name"]).shape[1::-1] == (entry["width"], entry["height"])
    assert load_truth(truth_file)[records[0]["file_name"]] == records[0]
