"""Checking annotations against the image files on disk, and remapping into the on-disk frame."""

import cv2
import numpy as np

from amateur_drawings.coco import CocoDataset
from amateur_drawings.coco.masks import mask_bbox_xywh, mask_to_polygon, polygons_to_mask
from amateur_drawings.coco.schema import category_dict
from amateur_drawings.images.files import check_image_files, remap_to_disk_frames, summarize, write_image_report
from amateur_drawings.dataset_tools.stats import dataset_stats, stats_markdown

W, H = 200, 160


def _figure_mask() -> np.ndarray:
    mask = np.zeros((H, W), np.uint8)
    cv2.ellipse(mask, (100, 80), (30, 50), 0, 0, 360, 1, -1)
    return mask.astype(bool)


def _dataset() -> CocoDataset:
    mask = _figure_mask()
    keypoints = np.zeros((17, 3))
    keypoints[:, 0], keypoints[:, 1], keypoints[:, 2] = 100, np.linspace(40, 120, 17), 2
    images, annotations = [], []
    for i in range(1, 6):
        images.append({"id": i, "file_name": f"{i}.png", "width": W, "height": H,
                       "attributes": {"schema": "tadpole" if i % 2 else "conventional", "nuisances": {"blur": i > 3}}})
        annotations.append({"id": i, "image_id": i, "category_id": 1, "iscrowd": 0, "area": float(mask.sum()),
                            "bbox": mask_bbox_xywh(mask).tolist(), "segmentation": [mask_to_polygon(mask).tolist()],
                            "keypoints": keypoints.ravel().tolist(), "num_keypoints": 17})
    return CocoDataset.from_dict({"images": images, "annotations": annotations, "categories": [category_dict()]})


def _write_images(folder, dataset):
    folder.mkdir()
    image = np.full((H, W, 3), 255, np.uint8)
    image[_figure_mask()] = (30, 30, 200)
    x, y, w, h = (int(v) for v in dataset.annotations.bbox_xywh[0])
    cv2.imwrite(str(folder / "1.png"), image)  # recorded size
    cv2.imwrite(str(folder / "2.png"), cv2.resize(image, (W // 2, H // 2), interpolation=cv2.INTER_AREA))  # rescale
    crop = image[y:y + h, x:x + w]
    cv2.imwrite(str(folder / "3.png"), cv2.resize(crop, (w // 2, h // 2), interpolation=cv2.INTER_AREA))  # crop+down
    cv2.imwrite(str(folder / "4.png"), np.zeros((37, 150, 3), np.uint8))  # inconsistent
    # 5.png missing


def test_statuses_and_report(tmp_path):
    dataset = _dataset()
    _write_images(tmp_path / "images", dataset)
    statuses = {s.image_id: s for s in check_image_files(dataset, tmp_path / "images")}
    assert [statuses[i].status for i in range(1, 6)] == ["ok", "remappable", "remappable", "inconsistent", "missing"]
    assert statuses[3].frame.kind == "crop"
    assert "5.png" in statuses[5].reason
    assert summarize(list(statuses.values())) == {"ok": 1, "remappable": 2, "inconsistent": 1, "missing": 1,
                                                  "unreadable": 0, "outside": 0}
    report = write_image_report(list(statuses.values()), tmp_path / "report.json")
    assert "inconsistent" in report.read_text()


def test_remap_puts_annotations_on_the_disk_image(tmp_path):
    dataset = _dataset()
    _write_images(tmp_path / "images", dataset)
    statuses = check_image_files(dataset, tmp_path / "images")
    remapped = remap_to_disk_frames(dataset, statuses)
    for image_id in (2, 3):
        record = remapped.image(image_id)
        disk = cv2.imread(str(tmp_path / "images" / record.file_name))
        assert (record.width, record.height) == (disk.shape[1], disk.shape[0])
        annotation = remapped.annotations_for(image_id)[0]
        mask = annotation.mask(record.height, record.width)
        figure = (disk[:, :, 2] > 100) & (disk[:, :, 0] < 100)  # the figure pixels (imread gives BGR)
        iou = (mask & figure).sum() / (mask | figure).sum()
        assert iou > 0.85
        x, y, w, h = annotation.bbox_xywh
        assert abs((x + w / 2) - mask.nonzero()[1].mean()) < 2
        assert np.all(annotation.keypoints[:, 0] < record.width) and np.all(annotation.keypoints[:, 1] < record.height)
    # untouched images keep their annotations exactly
    assert np.array_equal(remapped.annotations_for(1)[0].bbox_xywh, dataset.annotations_for(1)[0].bbox_xywh)
    assert np.array_equal(dataset.annotations_for(2)[0].bbox_xywh, _dataset().annotations_for(2)[0].bbox_xywh)


def test_stats_count_attributes_and_keypoints():
    stats = dataset_stats(_dataset())
    assert stats["num_images"] == 5 and stats["num_annotations"] == 5
    assert stats["attributes"]["schema"] == {"conventional": 2, "tadpole": 3}
    assert stats["attributes"]["nuisances.blur"] == {"False": 3, "True": 2}
    assert stats["keypoint_visibility"]["nose"] == {"v0": 0, "v1": 0, "v2": 5}
    assert stats["segmentation"]["polygon"] == 5
    text = stats_markdown(stats)
    assert "| nose | 0 | 0 | 5 |" in text and "tadpole: 3" in text
