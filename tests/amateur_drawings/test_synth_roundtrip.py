"""synth -> COCO file -> pycocotools.COCO and our loader -> identical annotations; ground truth is self-consistent."""

import contextlib
import io

import numpy as np
import pytest
from pycocotools.coco import COCO

from amateur_drawings.coco import load_coco, save_coco
from amateur_drawings.coco.masks import mask_bbox_xywh
from amateur_drawings.synth import SynthConfig, write_dataset


@pytest.fixture(scope="module")
def synth_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("roundtrip")
    config = SynthConfig.model_validate({"photo": {"image_long_side_px": 256}})
    write_dataset(out, 8, seed=5, workers=1, config=config, noisy=True)
    return out


def _pycocotools(path) -> COCO:
    with contextlib.redirect_stdout(io.StringIO()):
        return COCO(str(path))


@pytest.mark.parametrize("name", ["annotations.json", "annotations_noisy.json"])
def test_pycocotools_and_ours_agree(synth_dir, tmp_path, name):
    ours = load_coco(synth_dir / name)
    reference = _pycocotools(synth_dir / name)
    assert sorted(reference.getImgIds()) == sorted(ours.image_ids)
    mine = {a["id"]: a for a in ours.to_dict()["annotations"]}
    assert mine.keys() == reference.anns.keys()
    for ann_id, theirs in reference.anns.items():
        assert mine[ann_id] == theirs
    # and after our writer, pycocotools still reads the same thing
    save_coco(ours, tmp_path / name)
    again = _pycocotools(tmp_path / name)
    assert again.anns == reference.anns
    assert again.imgs == reference.imgs


def test_ground_truth_is_consistent(synth_dir):
    dataset = load_coco(synth_dir / "annotations.json")
    reference = _pycocotools(synth_dir / "annotations.json")
    for annotation in dataset.iter_annotations():
        image = dataset.image(annotation.image_id)
        mask = annotation.mask(image.height, image.width)
        assert np.array_equal(mask, reference.annToMask(reference.anns[annotation.id]).astype(bool))
        assert len(annotation.polygons) == 1  # a single-polygon silhouette
        # boxes are tight around masks (the polygon's raster may differ from the pixel mask by a pixel)
        assert np.abs(mask_bbox_xywh(mask) - annotation.bbox_xywh).max() <= 1.5
        # every labelled keypoint lies on (or within 2 px of) its mask
        ys, xs = np.nonzero(mask)
        for x, y, v in annotation.keypoints:
            if v > 0:
                assert np.min((xs + 0.5 - x) ** 2 + (ys + 0.5 - y) ** 2) <= 2.0**2
