"""COCO data model and I/O for the Amateur Drawings annotations."""

from amateur_drawings.coco.dataset import Annotation, CocoDataset, ImageRecord
from amateur_drawings.coco.io import load_coco, save_coco, write_skip_report
from amateur_drawings.coco.ops import merge, subset
from amateur_drawings.coco.problems import Problem

__all__ = [
    "Annotation", "CocoDataset", "ImageRecord", "Problem", "load_coco", "merge", "save_coco", "subset",
    "write_skip_report",
]
