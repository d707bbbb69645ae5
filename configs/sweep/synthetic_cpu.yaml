# CPU scale (2 cores, a few minutes): the Table 1 experiment on a small synthetic dataset written on first use.
# Tiny trunks, 128-px photos, a handful of iterations per run: it exercises the pipeline, not the paper's numbers.
annotations: work_dirs/synthetic_cpu_data/annotations.json
images_dir: work_dirs/synthetic_cpu_data/images
noisy_annotations: work_dirs/synthetic_cpu_data/annotations_noisy.json
synthetic:
  num_images: 24
  image_long_side_px: 128
splits:
  val_size: 4
  pool_size: 20
sizes: [5, 20]
seeds: [0, 1]
tasks:
  detector:
    config: configs/train/maskrcnn_r18_synthetic.yaml
    overrides: ["schedule.max_iterations=1", "task.min_size=96", "task.max_size=128", "task.model.min_size=96",
                "task.model.max_size=128", "evaluation.interval_epochs=0", "data.val_batch_size=4"]
  pose:
    config: configs/train/pose_r18_synthetic.yaml
    overrides: ["schedule.max_iterations=6", "evaluation.interval_epochs=0"]
