# The longer recipe, the default before issue 20's fast one (configs/models_build/default.yaml): 1,200 photos, the
# detector 1,800 iterations, the pose model 1,600, the same models and inputs. Measured before the hard negatives and
# today's generator: 23 min 47 s on the shared 2-core machine at a load average of 5-7 (19.7 CPU minutes); with the
# per-iteration CPU measured on today's recipe, about 26 minutes on 2 idle cores. Its models on today's generator
# were never trained (docs/results/models.md).
#   amateur-drawings models build OUT_DIR --config configs/models_build/long.yaml
_base_: default.yaml
data:
  num_images: 1200
  val_images: 60
detector:
  config: configs/train/maskrcnn_r18w16_sweep_cpu.yaml
  overrides: ["task.model.min_size=224", "task.model.max_size=288", "task.train_on_empty_images=true",
              "schedule.max_iterations=1800", "schedule.warmup_iterations=100", "schedule.step_iterations=[1500]",
              "evaluation.interval_iterations=300", "checkpoint.interval_iterations=100", "early_stopping.patience=3",
              "data.val_batch_size=4"]
pose:
  config: configs/train/pose_r18w32_sweep_cpu.yaml
  overrides: ["task.model.input_size_wh=[96,128]", "schedule.max_iterations=1600", "schedule.warmup_iterations=100",
              "schedule.step_iterations=[1350]", "evaluation.interval_iterations=200",
              "checkpoint.interval_iterations=100", "early_stopping.patience=3", "task.photo_prob=0.5"]
