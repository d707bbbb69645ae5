# CPU-scale pose model for the training-set-size sweeps from scratch: SimpleBaseline on ResNet-18 at half width
# (stages of 32-256 channels), three 64-channel deconvolutions, 64x96 crops (the paper's 0.75 aspect ratio),
# heatmaps 16x24: ~3M weights, ~12 MB per best.pth. No ImageNet file fits it.
_base_: pose_r18_cpu.yaml
trunk_width: 32
input_size_wh: [64, 96]
deconv_channels: 64
