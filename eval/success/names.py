"""The names the parts of ``eval success`` share: the prediction sources that are not model files and the
segmentation choices, in report order."""

from __future__ import annotations

from amateur_drawings.segment.selector import IMAGE_PROCESSING, MASKRCNN

#: Detector / pose sources besides a model file: ground truth, ground truth through a 28 x 28 mask head, the records
#: of a COCO results file.
GT, GT_MASK28, RESULTS = "gt", "gt-mask28", "results"
SELECTOR = "selector"
#: The segmentation choices, in report order.
CHOICES: tuple[str, ...] = (MASKRCNN, IMAGE_PROCESSING, SELECTOR)
CHOICE_LABELS = {MASKRCNN: "Mask R-CNN mask", IMAGE_PROCESSING: "image-processing mask", SELECTOR: "selector"}
