# mmdetection's default schedule ("1x") and optimizer: SGD lr 0.02 at a batch of 8 (scaled linearly to the effective
# batch), momentum 0.9, weight decay 1e-4; 12 epochs, lr x0.1 after epochs 8 and 11, linear warm-up over the first
# 500 iterations from 0.001 of the lr. "Trained until convergence" (paper): early stopping on val bbox mAP.
optimizer:
  name: sgd
  lr: 0.02
  lr_reference_batch: 8
  momentum: 0.9
  weight_decay: 0.0001
schedule:
  epochs: 12
  warmup_iterations: 500
  warmup_ratio: 0.001
  step_epochs: [8, 11]
  gamma: 0.1
evaluation:
  interval_epochs: 1
early_stopping:
  enabled: true
  metric: bbox_mAP
  patience: 3
