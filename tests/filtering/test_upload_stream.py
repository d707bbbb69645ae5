import pytest

from amateur_drawings.errors import ImageLoadError
from amateur_drawings.images import load_image
from filtering.upload_stream import OUT_OF_DOMAIN_KINDS, load_truth, plan_stream


def test_plan_has_the_requested_mix_and_consistent_duplicate_groups():
    records = plan_stream(200, seed=0, out_of_domain_fraction=0.25, near_duplicate_fraction=0.15, num_unreadable=3)
    kinds = [r["kind"] for r in records]
    assert kinds.count("unreadable") == 3
    assert sum(k in OUT_OF_DOMAIN_KINDS for k in kinds) == round(197 * 0.25)
    assert kinds.count("near_duplicate") == round(197 * 0.15)
    originals = {r["drawing_index"] for r in records if r["kind"] == "drawing"}
    for record in records:
        if record["kind"] == "near_duplicate":
            assert record["drawing_index"] in originals and record["duplicate_group"] == record["drawing_index"]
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

    from filtering.upload_stream import _box_through, rephotograph

    image = np.full((120, 90, 3), 255, np.uint8)
    image[40:80, 30:60] = 0  # a dark "figure"
    new, homography = rephotograph(np.random.default_rng(0), image, strength=0.5)
    x, y, w, h = _box_through(homography, np.array([30.0, 40.0, 30.0, 40.0]), new.shape[1], new.shape[0])
    inside = new[int(y) + 3:int(y + h) - 3, int(x) + 3:int(x + w) - 3].mean()
    assert inside < 90 < new.mean()  # the mapped box lands on the dark patch
