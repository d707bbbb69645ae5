# Paper, Section 6 / Table 1: nested training sets of 10..2,000 clean images, the same 500-image val set for all,
# and the noisy row (every image but val, user-accepted labels), for the detector and the pose model.
# Splits: `amateur-drawings data split` writes them (or leave splits_dir out to have the sweep draw them).
annotations: data/amateur_drawings/amateur_drawings_annotations.json
images_dir: data/amateur_drawings
# The released labels ARE the user-accepted (noisy) ones: the noisy row trains on the same file, every image but val.
noisy_annotations: data/amateur_drawings/amateur_drawings_annotations.json
splits_dir: data/amateur_drawings/splits
sizes: [10, 100, 250, 500, 1000, 1500, 2000]
seeds: [0, 1, 2]
tasks:
  detector:
    config: configs/train/maskrcnn_r50_paper.yaml
  pose:
    config: configs/train/pose_r50_paper.yaml
