# CPU scale, training-set-size sweeps (configs/sweep/synthetic_cpu.yaml, quickstart.yaml): a pose model that learns
# from scratch in a couple of minutes on 2 cores.
# Model: configs/models/pose_r18w32_cpu.yaml (ResNet-18 at half width, 64x96 crops, 16x24 heatmaps).
# Schedule: a fixed iteration budget whatever the training set size (schedule.max_iterations, lr step at a fixed
# iteration), evaluated every evaluation.interval_iterations with early stopping on val keypoints mAP (best.pth
# keeps the best weights): every run takes the same number of gradient steps on the same number of crops; the
# paper's "until convergence" with early stopping, within a fixed budget.
_base_: [_base_/data_synthetic.yaml, _base_/schedule_mmpose_210e.yaml]
task:
  name: pose
  model:
    # = configs/models/pose_r18w32_cpu.yaml (a nested _base_ is not allowed, so it is spelt out here)
    backbone: resnet18
    trunk_width: 32
    input_size_wh: [64, 96]
    heatmap_stride: 4
    deconv_channels: 64
  sigma: 2.0
data:
  batch_size: 16
  accumulation_steps: 1
  val_batch_size: 32
optimizer:
  name: adam
  lr: 0.001
  scale_lr: false   # tuned at batch 16
  weight_decay: 0.0
schedule:
  epochs: 100000    # the budget is max_iterations
  max_iterations: 200
  warmup_iterations: 30
  step_epochs: []
  step_iterations: [160]
evaluation:
  interval_epochs: 0
  interval_iterations: 40
early_stopping:
  patience: 2
checkpoint:
  interval_iterations: 40
log_interval: 10
# One thread: on a shared 2-core machine two OpenMP threads stall at every barrier when another process holds a
# core (measured 3-4x slower per step under load). threads=2 when the machine is yours.
threads: 1
