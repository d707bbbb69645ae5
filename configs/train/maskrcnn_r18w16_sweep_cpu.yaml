# CPU scale, training-set-size sweeps (configs/sweep/synthetic_cpu.yaml, quickstart.yaml): a detector that learns
# from scratch in a couple of minutes on 2 cores, on 128-px synthetic photos.
# Model: configs/_base_/models/maskrcnn_r18w16_cpu.yaml (~1.9M weights, ~8 MB per best.pth).
# Schedule: configs/_base_/schedules/fixed_budget_cpu.yaml (the same budget for every training set size).
_base_: [../_base_/datasets/train_synthetic.yaml, ../_base_/schedules/mmdet_1x.yaml,
         ../_base_/schedules/fixed_budget_cpu.yaml]
task:
  name: detector
  model:
    _base_: ../_base_/models/maskrcnn_r18w16_cpu.yaml
data:
  batch_size: 4
  val_batch_size: 8
optimizer:
  scale_lr: false    # tuned at batch 4
  grad_clip_norm: 10.0
schedule:
  max_iterations: 300
  warmup_iterations: 40
  step_iterations: [240]
evaluation:
  interval_iterations: 60
checkpoint:
  interval_iterations: 60
