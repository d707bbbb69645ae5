# CPU scale, training-set-size sweeps (configs/sweep/synthetic_cpu.yaml, quickstart.yaml): a pose model that learns
# from scratch in a couple of minutes on 2 cores.
# Model: configs/_base_/models/pose_r18w32_cpu.yaml (ResNet-18 at half width, 64x96 crops, 16x24 heatmaps).
# Schedule: configs/_base_/schedules/fixed_budget_cpu.yaml (the same budget for every training set size).
_base_: [../_base_/datasets/train_synthetic.yaml, ../_base_/schedules/mmpose_210e.yaml,
         ../_base_/schedules/fixed_budget_cpu.yaml]
task:
  name: pose
  model:
    _base_: ../_base_/models/pose_r18w32_cpu.yaml
data:
  batch_size: 16
  accumulation_steps: 1
  val_batch_size: 32
optimizer:
  lr: 0.001
  scale_lr: false   # tuned at batch 16
schedule:
  max_iterations: 200
  warmup_iterations: 30
  step_iterations: [160]
evaluation:
  interval_iterations: 40
checkpoint:
  interval_iterations: 40
