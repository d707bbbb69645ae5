# CPU-scale pose model: ResNet-18 SimpleBaseline from random initialisation on 96x128 crops (same 0.75 aspect
# ratio as the paper's 192x256), heatmaps 24x32. Use backbone_weights (resnet18-f37072fd.pth) if you have the file.
_base_: pose_r50_paper.yaml
backbone: resnet18
backbone_weights: null
input_size_wh: [96, 128]
deconv_channels: 128
