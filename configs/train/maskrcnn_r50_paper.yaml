# Paper, "Figure Detection": Mask R-CNN R50-FPN from COCO weights, trunk frozen, one class (human figure);
# SGD lr 0.02, momentum 0.9, weight decay 1e-4, minibatch 8; mmdetection defaults otherwise (1x schedule).
# On N GPUs: torchrun --nproc_per_node=N with data.batch_size=8/N; the lr follows the total batch.
_base_: [../_base_/datasets/train_amateur_drawings.yaml, ../_base_/schedules/mmdet_1x.yaml]
task:
  name: detector
  model:
    _base_: ../_base_/models/maskrcnn_r50_fpn_paper.yaml
data:
  batch_size: 8
  accumulation_steps: 1
checkpoint:
  interval_iterations: 500
