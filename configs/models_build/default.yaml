# `amateur-drawings models build OUT_DIR`: the default detector and pose models (training/models_build.py).
# The recipe, chosen for transfer to real drawings and measured with `amateur-drawings eval real` on the shipped
# characters (docs/results/models.md; char3 held out while choosing): 23 min 47 s on the shared 2-core machine at
# a load average of 5-7 (19.7 CPU minutes), well inside 45 minutes on an idle one.
# - data: the synthetic generator's default, calibrated to real drawings (amateur_drawings/synth/config.py), 1,200
#   photos at a 384 px long side (the sweeps use 128 px: thin real strokes and a small figure on a whole sheet need
#   the pixels); the domain randomisation is the generator's own (paper, medium, table, perspective, light, colour
#   cast, shadow, blur, noise, JPEG), plus the trainers' flips (both models) and scale/rotation (pose);
# - detector: the CPU sweep's narrow Mask R-CNN (ResNet-18 at quarter width) at 224-288 px instead of 96-128;
#   1,800 iterations of batch 4, lr step at 1,500. Shorter schedules drew boxes far too large on photos of a whole
#   sheet: box IoU 0.40 on the real drawings' synthetic photos at 300 iterations, 0.66 at 600 (short.yaml), 0.89 here;
# - pose: the CPU sweep's SimpleBaseline (ResNet-18 at half width) on 96x128 crops instead of 64x96; 1,600
#   iterations of batch 16, lr step at 1,350;
# - both trained at once (two single-threaded processes), early stopping on the synthetic validation set.
data:
  num_images: 1200
  val_images: 60
  seed: 0
  workers: 2
  synth:
    photo:
      image_long_side_px: 384
    # Hard negatives (issue 20): 4% blank pages, 8% pages of scenery only; the detector trains on them
    # (task.train_on_empty_images), so the page and a drawn house are not taken for the figure.
    page:
      blank_page_prob: 0.04
      scenery_page_prob: 0.08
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
              "checkpoint.interval_iterations=100", "early_stopping.patience=3"]
device: auto
parallel_training: true
evaluate_sample_characters: true
