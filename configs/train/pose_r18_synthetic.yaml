# CPU scale: the pose pipeline end to end on the synthetic quickstart data in a few minutes on 2 cores.
# ResNet-18 trunk from scratch, 64x96 crops, batch 4 x 2 accumulation.
_base_: [../_base_/datasets/train_synthetic.yaml, ../_base_/schedules/mmpose_210e.yaml]
task:
  name: pose
  model:
    _base_: ../_base_/models/pose_r18_cpu.yaml
    input_size_wh: [64, 96]
    deconv_channels: 64
data:
  batch_size: 4
  accumulation_steps: 2
  val_batch_size: 8
optimizer:
  scale_lr: false   # 8 crops at 5e-4 / 64 would barely move; small runs keep the paper's lr
schedule:
  epochs: 6
  warmup_iterations: 10
  step_epochs: [5]
evaluation:
  interval_epochs: 2
early_stopping:
  patience: 2
checkpoint:
  interval_iterations: 10
threads: 2
