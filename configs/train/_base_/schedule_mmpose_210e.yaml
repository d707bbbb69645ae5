# mmpose's SimpleBaseline COCO schedule: 210 epochs, lr x0.1 after epochs 170 and 200, linear warm-up over 500
# iterations from 0.001, evaluation every 10 epochs. "Trained until convergence": early stopping on OKS mAP.
schedule:
  epochs: 210
  warmup_iterations: 500
  warmup_ratio: 0.001
  step_epochs: [170, 200]
  gamma: 0.1
evaluation:
  interval_epochs: 10
early_stopping:
  enabled: true
  metric: keypoints_mAP
  patience: 3
