# A faster recipe for `amateur-drawings models build` (issue 20, part 7): 800 photos instead of 1,200, the detector
# 800 iterations instead of 1,800, the pose model 1,200 instead of 1,600, same model sizes and inputs. It leans on
# the photo path's box from the figure's mask (amateur_drawings/inference/figure.py): the detector only has to find
# the figure, its mask refines the box, so the long detector schedule that tightened boxes is no longer needed.
#   amateur-drawings models build OUT_DIR --config configs/models_build/fast.yaml
_base_: default.yaml
data:
  num_images: 800
  val_images: 40
detector:
  config: configs/train/maskrcnn_r18w16_sweep_cpu.yaml
  overrides: ["task.model.min_size=224", "task.model.max_size=288", "task.train_on_empty_images=true",
              "schedule.max_iterations=800", "schedule.warmup_iterations=60", "schedule.step_iterations=[650]",
              "evaluation.interval_iterations=200", "checkpoint.interval_iterations=50", "early_stopping.patience=3",
              "data.val_batch_size=4"]
pose:
  config: configs/train/pose_r18w32_sweep_cpu.yaml
  overrides: ["task.model.input_size_wh=[96,128]", "schedule.max_iterations=1200", "schedule.warmup_iterations=60",
              "schedule.step_iterations=[1000]", "evaluation.interval_iterations=200",
              "checkpoint.interval_iterations=50", "early_stopping.patience=3"]
