# Paper, "Pose Estimation": SimpleBaseline ResNet-50 (ImageNet trunk) with a heatmap head on 192x256 crops,
# MSE loss, Adam lr 5e-4, minibatch 512; mmpose defaults otherwise (210 epochs, steps at 170 and 200, flip test).
# 512 = 64 crops x 8 accumulation steps on one device; on N GPUs use data.accumulation_steps=8/N.
_base_: [../_base_/datasets/train_amateur_drawings.yaml, ../_base_/schedules/mmpose_210e.yaml]
task:
  name: pose
  model:
    _base_: ../_base_/models/pose_r50_paper.yaml
  flip_test: true
data:
  batch_size: 64
  accumulation_steps: 8
  val_batch_size: 64
checkpoint:
  interval_iterations: 200
