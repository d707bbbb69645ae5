# CPU scale, training-set-size sweeps (configs/sweep/synthetic_cpu.yaml, quickstart.yaml): a detector that learns
# from scratch in a couple of minutes on 2 cores, on 128-px synthetic photos.
# Model: ResNet-18 at a quarter width (stages 16-128 channels) + a 64-channel FPN, a 256-d box MLP and a 2-conv
# mask head (configs/models/maskrcnn_r18w16_cpu.yaml): ~1.9M weights, ~8 MB per best.pth.
# Schedule: a fixed iteration budget whatever the training set size (schedule.max_iterations, lr step at a fixed
# iteration), evaluated every evaluation.interval_iterations with early stopping on val bbox mAP (best.pth keeps
# the best weights). Every run thus takes the same number of gradient steps on the same number of images; a small
# training set is seen for more epochs, and early stopping keeps its best point before it overfits. The paper
# trains each size "until convergence" with early stopping; this is that within a fixed budget.
_base_: [_base_/data_synthetic.yaml, _base_/schedule_mmdet_1x.yaml]
task:
  name: detector
  model:
    # = configs/models/maskrcnn_r18w16_cpu.yaml (a nested _base_ is not allowed, so it is spelt out here)
    backbone: resnet18
    trunk_width: 16
    freeze_trunk: false
    min_size: 96
    max_size: 128
    fpn_channels: 64
    box_head_dim: 256
    mask_head_channels: 64
    mask_head_layers: 2
    box_detections_per_img: 20
    rpn_pre_nms_top_n_train: 300
    rpn_post_nms_top_n_train: 300
    rpn_pre_nms_top_n_test: 150
    rpn_post_nms_top_n_test: 150
    box_batch_size_per_image: 64
  min_size: 96
  max_size: 128
data:
  batch_size: 4
  val_batch_size: 8
optimizer:
  name: sgd
  lr: 0.02
  scale_lr: false    # tuned at batch 4
  momentum: 0.9
  weight_decay: 0.0001
  grad_clip_norm: 10.0
schedule:
  epochs: 100000     # the budget is max_iterations
  max_iterations: 300
  warmup_iterations: 40
  step_epochs: []
  step_iterations: [240]
evaluation:
  interval_epochs: 0
  interval_iterations: 60
early_stopping:
  patience: 2
checkpoint:
  interval_iterations: 60
log_interval: 10
# One thread: on a shared 2-core machine two OpenMP threads stall at every barrier when another process holds a
# core (measured 3-4x slower per step under load). threads=2 when the machine is yours.
threads: 1
