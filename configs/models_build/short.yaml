# A shorter recipe than default.yaml (the detector 600 iterations instead of 800, the pose model 800 instead of
# 1,200): before the generator's issue-20 changes, 11-15 minutes on the shared 2-core machine, mean PCK@0.1 0.95 but
# box IoU 0.66 on the real drawings' synthetic photos (docs/results/models.md).
#   amateur-drawings models build OUT_DIR --config configs/models_build/short.yaml
_base_: default.yaml
data:
  num_images: 800
  val_images: 40
detector:
  config: configs/train/maskrcnn_r18w16_sweep_cpu.yaml
  overrides: ["task.model.min_size=224", "task.model.max_size=288", "task.train_on_empty_images=true",
              "schedule.max_iterations=600", "schedule.warmup_iterations=60", "schedule.step_iterations=[500]",
              "evaluation.interval_iterations=150", "checkpoint.interval_iterations=50", "early_stopping.patience=3",
              "data.val_batch_size=4"]
pose:
  config: configs/train/pose_r18w32_sweep_cpu.yaml
  overrides: ["task.model.input_size_wh=[96,128]", "schedule.max_iterations=800", "schedule.warmup_iterations=60",
              "schedule.step_iterations=[650]", "evaluation.interval_iterations=200", "checkpoint.interval_iterations=50",
              "early_stopping.patience=3", "task.photo_prob=0.5"]
