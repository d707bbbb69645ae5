# CPU-scale detector for the training-set-size sweeps from scratch: ResNet-18 at a quarter width (stages of 16, 32,
# 64, 128 channels; about 1/16 of ResNet-18's trunk compute), a 64-channel FPN, a 256-d box MLP and a 2-conv
# 64-channel mask head: ~1.9M weights (torchvision's R50 Mask R-CNN: 44M), so a best.pth is ~8 MB. No weights file
# fits it; it trains from scratch (freeze_trunk: false).
_base_: maskrcnn_r18_cpu.yaml
trunk_width: 16
min_size: 96
max_size: 128
fpn_channels: 64
box_head_dim: 256
mask_head_channels: 64
mask_head_layers: 2
box_detections_per_img: 20
