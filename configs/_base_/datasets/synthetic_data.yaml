# The embedded default dataset: synthetic photos of children's drawings (amateur_drawings.synth.SynthConfig).
# Every field of SynthConfig has a default; list here only what an experiment should see and change.
num_images: 200
seed: 0
workers: 2
noisy: true            # also write annotations_noisy.json ("user-accepted" labels, paper's modification rates)
synth:
  figure:
    # Calibrated to real children's drawings with `amateur-drawings data compare` (docs/data.md, "Comparing to
    # real drawings"): tuned on the shipped characters char1 and char2, char3 held out, and on the real-dataset
    # statistics quoted in issue 11. Lengths are in torsos (mid-shoulder to mid-hip); see
    # amateur_drawings/synth/config.py (ProportionConfig) for each number's source. Values equal the defaults.
    schema_weights: {tadpole: 0.07, transitional: 0.05, conventional: 0.88}   # char1-3 are all conventional
    style_weights: {stick: 0.15, hollow: 0.55, solid: 0.3}                    # none of char1-3 is a stick figure
    arm_pose_weights: {down: 0.2, out: 0.55, up: 0.25}   # real shoulder angles 61-121 deg (char1, char2)
    proportions:
      arm_length: [0.6, 1.05]       # shoulder-wrist: char1 0.74, char2 1.01, issue 0.82
      upper_arm_share: [0.42, 0.53]
      leg_length: [0.7, 1.15]       # hip-ankle: char1 1.01, char2 1.14, issue 1.03
      shoulder_width: [0.55, 1.25]  # char1 1.17, char2 0.57, issue 0.94
      hip_width: [0.42, 1.05]       # char1 0.88, char2 0.41
      head_radius: [0.34, 0.56]     # nose 0.68-0.71 torsos above the mid-shoulder (char1, char2)
  photo:
    image_long_side_px: 512
  label_noise:
    bbox_rate: 0.35     # paper: 35% of boxes modified by users
    mask_rate: 0.20     # 20% of masks
    keypoints_rate: 0.29  # 29% of skeletons
