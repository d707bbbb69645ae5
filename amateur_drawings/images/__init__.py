"""Images on disk: the one image loader (``load``), the recorded vs on-disk coordinate frames (``frames``) and the
check of an annotation file against its image files (``files``)."""
