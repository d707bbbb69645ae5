"""COCO data model and I/O for the Amateur Drawings annotations."""

from amateur_drawings.util.lazy_exports import lazy_exports

#: Each public name and the module that defines it: imported on first use (PEP 562), so that a light module of this
#: package (``coco.schema``'s keypoint names, which the animation's rig reads) does not import pycocotools and the
#: JSON reader with it.
_EXPORTS = {
    "dataset": ("Annotation", "CocoDataset", "ImageRecord"),
    "io": ("load_coco", "save_coco", "write_skip_report"),
    "ops": ("merge", "subset"),
    "problems": ("Problem",),
}
_MODULE_OF = {name: f"{__name__}.{module}" for module, names in _EXPORTS.items() for name in names}
__getattr__, __dir__ = lazy_exports(globals(), _MODULE_OF)

__all__ = [
    "Annotation", "CocoDataset", "ImageRecord", "Problem", "load_coco", "merge", "save_coco", "subset",
    "write_skip_report",
]
