# The embedded synthetic dataset as `amateur-drawings quickstart` writes it (./quickstart_out).
data:
  annotations: quickstart_out/data/annotations.json
  images_dir: quickstart_out/data/images
  splits_dir: quickstart_out/splits
  train_size: 10
  num_workers: 0
