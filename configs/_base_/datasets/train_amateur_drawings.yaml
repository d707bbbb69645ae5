# The Amateur Drawings dataset on disk (docs/training.md, "Training on the real dataset"): the annotation file, the
# folder its image file_names are relative to, and the splits written by `amateur-drawings data split`.
data:
  annotations: data/amateur_drawings/amateur_drawings_annotations.json
  images_dir: data/amateur_drawings
  splits_dir: data/amateur_drawings/splits
  train_size: 2000
  num_workers: 4
