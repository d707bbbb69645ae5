# CPU scale (2 cores, ~10 minutes): the Table 1 experiment on a synthetic dataset written on first use (200 photos of
# drawings, 128 px long side, exact labels), one seed, training sets of 10, 40 and 160 images, val 40.
# Models trained from scratch (no weights files): configs/train/maskrcnn_r18w16_sweep_cpu.yaml (~1.9M weights) and
# configs/train/pose_r18w32_sweep_cpu.yaml (~3.2M). Every run of a task has the same fixed budget (detector: 300
# iterations of batch 4, lr step at 240, val every 60; pose: 200 iterations of batch 16, step at 160, val every 40)
# and stops early after 2 evaluations without improvement; best.pth holds its best weights. So the sizes differ only in how
# many distinct images the same number of gradient steps sees (the paper: each size trained to convergence with
# early stopping on val mAP). Training state (latest.pth) is deleted once a run has written its results.
#   amateur-drawings sweep configs/sweep/synthetic_cpu.yaml            # more seeds: --set seeds=[0,1]
annotations: work_dirs/synthetic_cpu_data/annotations.json
images_dir: work_dirs/synthetic_cpu_data/images
synthetic:
  num_images: 200
  image_long_side_px: 128
  workers: 2
splits:
  val_size: 40
  pool_size: 160
sizes: [10, 40, 160]
seeds: [0]
keep_training_state: false
tasks:
  detector:
    config: configs/train/maskrcnn_r18w16_sweep_cpu.yaml
  pose:
    config: configs/train/pose_r18w32_sweep_cpu.yaml
