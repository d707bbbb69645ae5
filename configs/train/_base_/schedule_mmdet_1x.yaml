# mmdetection's default schedule ("1x"): 12 epochs, lr x0.1 after epochs 8 and 11, linear warm-up over the first
# 500 iterations from 0.001 of the lr. "Trained until convergence" (paper): early stopping on val bbox mAP.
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
