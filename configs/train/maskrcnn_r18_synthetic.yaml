# CPU scale: the detector pipeline end to end on the synthetic quickstart data in a few minutes on 2 cores.
# ResNet-18 trunk trained from scratch (no weights on disk needed), 128-px images, batch 2 (lr scaled from 8).
_base_: [_base_/data_synthetic.yaml, _base_/schedule_mmdet_1x.yaml]
task:
  name: detector
  model:
    backbone: resnet18
    freeze_trunk: false
    min_size: 128
    max_size: 192
    box_detections_per_img: 20   # an untrained model fills all 100 slots; pasting their masks dominates CPU eval
    # One or two figures per 128-px image: far fewer proposals and sampled RoIs than COCO's defaults (2000 / 512),
    # which dominate a CPU step.
    rpn_pre_nms_top_n_train: 300
    rpn_post_nms_top_n_train: 300
    rpn_pre_nms_top_n_test: 150
    rpn_post_nms_top_n_test: 150
    box_batch_size_per_image: 64
    # Narrow heads (torchvision: FPN 256, box MLP 1024, mask head 4 x 256): the mask head on the positive RoIs
    # dominated the CPU step and the 12.5M-weight box MLP the checkpoint (latest.pth 247 MB -> ~100 MB). The trunk
    # stays ResNet-18 (width 64), so backbone_weights (resnet18-f37072fd.pth) still fit.
    fpn_channels: 64
    box_head_dim: 256
    mask_head_channels: 64
    mask_head_layers: 2
  min_size: 128
  max_size: 192
data:
  batch_size: 2
optimizer:
  name: sgd
  lr: 0.02
  lr_reference_batch: 8
  momentum: 0.9
  weight_decay: 0.0001
  grad_clip_norm: 10.0
schedule:
  epochs: 4
  warmup_iterations: 10
  step_epochs: [3]
early_stopping:
  patience: 2
checkpoint:
  interval_iterations: 10
threads: 2
