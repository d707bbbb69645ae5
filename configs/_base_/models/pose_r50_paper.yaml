# The paper's pose model (Section "Pose Estimation"): mmpose's top-down SimpleBaseline, ResNet-50 pretrained on
# ImageNet, 192x256 crops, heatmaps at stride 4 (48x64). Validates as training.models.PoseConfig.
#
# backbone_weights: torchvision's published ImageNet state dict (ResNet50_Weights.IMAGENET1K_V1, the weights mmpose's
# torchvision://resnet50 resolves to). Put the file at this path yourself, e.g. from
# https://download.pytorch.org/models/resnet50-0676ba61.pth; the sha256 is the file name's 8-hex-digit prefix.
backbone: resnet50
backbone_weights:
  path: weights/resnet50-0676ba61.pth
  sha256: 0676ba61
input_size_wh: [192, 256]
heatmap_stride: 4
deconv_layers: 3
deconv_channels: 256
deconv_kernel: 4
num_keypoints: 17
