# CPU-scale detector for the training-set-size sweeps from scratch: the narrow-head ResNet-18 detector with the trunk
# at a quarter width (stages of 16, 32, 64, 128 channels; about 1/16 of ResNet-18's trunk compute): ~1.9M weights
# (torchvision's R50 Mask R-CNN: 44M), so a best.pth is ~8 MB. No weights file fits it; it trains from scratch.
_base_: maskrcnn_r18_narrow_cpu.yaml
trunk_width: 16
min_size: 96
max_size: 128
