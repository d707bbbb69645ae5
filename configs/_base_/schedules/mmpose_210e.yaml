# mmpose's SimpleBaseline COCO schedule and optimizer: Adam lr 5e-4 at a batch of 512 (scaled linearly to the
# effective batch), no weight decay; 210 epochs, lr x0.1 after epochs 170 and 200, linear warm-up over 500 iterations
# from 0.001, evaluation every 10 epochs. "Trained until convergence": early stopping on OKS mAP.
optimizer:
  name: adam
  lr: 0.0005
  lr_reference_batch: 512
  weight_decay: 0.0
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
