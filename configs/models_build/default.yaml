# `amateur-drawings models build OUT_DIR`: the default detector and pose models (training/models_build.py).
# The recipe (issue 20; was configs/models_build/fast.yaml): 800 photos, the detector 800 iterations, the pose model
# 1,200. Its build, measured with `python bench/bench_models_build.py --config <this recipe> --keep OUT`: 115 min 53 s
# of wall time on the shared 2-core machine at a load average of 12-24, 1,301 CPU seconds (the build 697, the pose
# trainer 538, the data workers 66): projected from them, 12.2 minutes on 2 idle cores. The recipe it replaced
# (long.yaml: 1,200 photos, 1,800 + 1,600 iterations, the same models) costs, from the same per-iteration CPU, about
# 26 minutes there: more than the issue's 15. Its models: docs/results/models.md (char1-6, generator pages).
# - data: the synthetic generator's default, calibrated to real drawings (amateur_drawings/synth/config.py), at a
#   384 px long side (the sweeps use 128 px: thin real strokes and a small figure on a whole sheet need the pixels);
#   the domain randomisation is the generator's own (paper, medium, table, perspective, light, colour cast, shadow,
#   blur, noise, JPEG), plus the trainers' flips (both models) and scale/rotation (pose);
# - detector: the CPU sweep's narrow Mask R-CNN (ResNet-18 at quarter width) at 224-288 px, 800 iterations of
#   batch 4, lr step at 650. It only has to find the figure: the photo path boxes the figure from its mask
#   (amateur_drawings/inference/figure.py), so the long schedule that tightened the detector's own boxes is not needed;
# - pose: the CPU sweep's SimpleBaseline (ResNet-18 at half width) on 96x128 crops, 1,200 iterations of batch 16,
#   lr step at 1,000; fresh photo conditions on half the crops (task.photo_prob 0.5: 2.0 -> 2.6 ms of CPU a sample,
#   about 2% of an iteration; with the anti-aliased crops it did better than without on the real drawings' crops
#   and synthetic photos and on the real photos, within two seeds' spread: docs/results/models.md);
# - both trained at once (two single-threaded processes), early stopping on the synthetic validation set.
data:
  num_images: 800
  val_images: 40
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
              "schedule.max_iterations=800", "schedule.warmup_iterations=60", "schedule.step_iterations=[650]",
              "evaluation.interval_iterations=200", "checkpoint.interval_iterations=50", "early_stopping.patience=3",
              "data.val_batch_size=4"]
pose:
  config: configs/train/pose_r18w32_sweep_cpu.yaml
  overrides: ["task.model.input_size_wh=[96,128]", "schedule.max_iterations=1200", "schedule.warmup_iterations=60",
              "schedule.step_iterations=[1000]", "evaluation.interval_iterations=200",
              "checkpoint.interval_iterations=50", "early_stopping.patience=3", "task.photo_prob=0.5"]
device: auto
parallel_training: true
evaluate_sample_characters: true
