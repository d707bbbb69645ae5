# CPU-scale detector with narrow heads (torchvision: FPN 256, box MLP 1024, mask head 4 x 256): the mask head on the
# positive RoIs dominated the CPU step and the 12.5M-weight box MLP the checkpoint (latest.pth 247 MB -> ~100 MB).
# The trunk stays ResNet-18 at full width, so backbone_weights (resnet18-f37072fd.pth) still fit.
_base_: maskrcnn_r18_cpu.yaml
fpn_channels: 64
box_head_dim: 256
mask_head_channels: 64
mask_head_layers: 2
box_detections_per_img: 20   # an untrained model fills all 100 slots; pasting their masks dominates CPU eval
