# CPU scale: the detector pipeline end to end on the synthetic quickstart data in a few minutes on 2 cores.
# ResNet-18 trunk trained from scratch (no weights on disk needed), narrow heads, 128-px images, batch 2 (the lr
# scaled from mmdetection's 0.02 at batch 8).
_base_: [../_base_/datasets/train_synthetic.yaml, ../_base_/schedules/mmdet_1x.yaml]
task:
  name: detector
  model:
    _base_: ../_base_/models/maskrcnn_r18_narrow_cpu.yaml
data:
  batch_size: 2
optimizer:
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
