"""The project's exception family.

Every message names the file, the record and the field it is about, so that the CLI can print it as one
line and a user can find the problem without a traceback.
"""

from __future__ import annotations


class AmateurDrawingsError(Exception):
    """Base class of every error this toolkit raises on purpose."""


class AnnotationError(AmateurDrawingsError):
    """A COCO annotation file (or one of its records) is malformed."""

    def __init__(self, message: str, problems: list | None = None, hint: str | None = None):
        super().__init__(message)
        #: The full list of :class:`amateur_drawings.coco.validate.Problem` found, when known.
        self.problems = list(problems or [])
        #: What to do about the problems; None: run `data validate` on the file (the CLI's default hint), which
        #: is wrong where the records never were a COCO file on disk (an import from Label Studio or CVAT).
        self.hint = hint


class ImageLoadError(AmateurDrawingsError):
    """An image file cannot be read, is corrupt, truncated or too large."""


class ConfigError(AmateurDrawingsError):
    """A configuration file or override is invalid."""


class SegmentationError(AmateurDrawingsError):
    """Segmentation found no figure in the image."""


class SplitError(AmateurDrawingsError):
    """A split cannot be made (too few images) or a split manifest is invalid."""


class OutputError(AmateurDrawingsError):
    """An output would replace one of the command's own inputs."""
