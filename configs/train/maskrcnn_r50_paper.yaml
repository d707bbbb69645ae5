# Paper, "Figure Detection": Mask R-CNN R50-FPN from COCO weights, trunk frozen, one class (human figure);
# SGD lr 0.02, momentum 0.9, weight decay 1e-4, minibatch 8; mmdetection defaults otherwise (1x schedule).
# On N GPUs: torchrun --nproc_per_node=N with data.batch_size=8/N; the lr follows the total batch.
_base_: [_base_/data_amateur_drawings.yaml, _base_/schedule_mmdet_1x.yaml]
task:
  name: detector
  model:
    backbone: resnet50
    # torchvision's MaskRCNN_ResNet50_FPN_Weights.COCO_V1 file; the name ends in its sha256 prefix.
    weights: {path: weights/maskrcnn_resnet50_fpn_coco-bf2d0c1e.pth, sha256: bf2d0c1e}
    freeze_trunk: true
    min_size: 800
    max_size: 1333
  # Resize once in the data pipeline to Mask R-CNN's own scale (saves moving full-size masks around).
  min_size: 800
  max_size: 1333
data:
  batch_size: 8
  accumulation_steps: 1
optimizer:
  name: sgd
  lr: 0.02
  lr_reference_batch: 8
  momentum: 0.9
  weight_decay: 0.0001
checkpoint:
  interval_iterations: 500
