"""Figure segmentation: the paper's image-processing method (``image_processing``) and the per-image choice between
its mask and the Mask R-CNN mask (``selector``)."""
