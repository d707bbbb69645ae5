"""The correction step of the paper's system: a browser editor for boxes, masks and joints.

``amateur-drawings annotate`` serves :mod:`editor.html <amateur_drawings.annotate.server>` from a small local server
over a COCO file with its images (:class:`~amateur_drawings.annotate.sources.CocoSource`, corrections written to a
new file) or a character folder (:class:`~amateur_drawings.annotate.sources.CharacterSource`, corrected in place
with a backup). :mod:`~amateur_drawings.annotate.labelstudio` and :mod:`~amateur_drawings.annotate.cvat` convert to and from
Label Studio and CVAT. No torch.
"""

from amateur_drawings.annotate.records import EDITS_KEY, AnnotateError, StaleSaveError, edit_counts
from amateur_drawings.annotate.server import EditorServer
from amateur_drawings.annotate.sources import CharacterSource, CocoSource, open_source

__all__ = ["EDITS_KEY", "AnnotateError", "CharacterSource", "CocoSource", "EditorServer", "StaleSaveError",
           "edit_counts", "open_source"]
