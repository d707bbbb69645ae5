# Paper, "Pose Estimation": SimpleBaseline ResNet-50 (ImageNet trunk) with a heatmap head on 192x256 crops,
# MSE loss, Adam lr 5e-4, minibatch 512; mmpose defaults otherwise (210 epochs, steps at 170 and 200, flip test).
# 512 = 64 crops x 8 accumulation steps on one device; on N GPUs use data.accumulation_steps=8/N.
_base_: [_base_/data_amateur_drawings.yaml, _base_/schedule_mmpose_210e.yaml]
task:
  name: pose
  model:
    backbone: resnet50
    # torchvision's ResNet50_Weights.IMAGENET1K_V1 file; the name ends in its sha256 prefix.
    backbone_weights: {path: weights/resnet50-0676ba61.pth, sha256: 0676ba61}
    input_size_wh: [192, 256]
    heatmap_stride: 4
  sigma: 2.0
  flip_test: true
data:
  batch_size: 64
  accumulation_steps: 8
  val_batch_size: 64
optimizer:
  name: adam
  lr: 0.0005
  lr_reference_batch: 512
  weight_decay: 0.0
checkpoint:
  interval_iterations: 200
