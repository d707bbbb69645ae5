# The embedded default dataset: synthetic photos of children's drawings (amateur_drawings.synth.SynthConfig).
# Every field of SynthConfig has a default; list here only what an experiment should see and change.
num_images: 200
seed: 0
workers: 2
noisy: true            # also write annotations_noisy.json ("user-accepted" labels, paper's modification rates)
synth:
  photo:
    image_long_side_px: 512
  label_noise:
    bbox_rate: 0.35     # paper: 35% of boxes modified by users
    mask_rate: 0.20     # 20% of masks
    keypoints_rate: 0.29  # 29% of skeletons
