# The paper's text (Section 4.2): resize to width 400, grayscale, Gaussian adaptive threshold over an 8-pixel
# neighbourhood (OpenCV block size 2*8+1 = 17) with C = 115. See docs/segmentation.md on the discrepancy.
_base_: reference.yaml
grayscale: luminance
threshold_block_size_px: 17
threshold_offset_c: 115.0
resize_width_px: 400
