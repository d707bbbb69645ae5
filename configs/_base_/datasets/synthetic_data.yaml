# The embedded default dataset: synthetic photos of children's drawings (amateur_drawings.synth.SynthConfig).
# Every field of SynthConfig has a default; list here only what an experiment should see and change.
num_images: 200
seed: 0
workers: 2
noisy: true            # also write annotations_noisy.json ("user-accepted" labels, paper's modification rates)
synth:
  figure:
    # Calibrated to the real dataset with `amateur-drawings data compare` (docs/data.md, "Comparing to real
    # drawings"): the medians over 178k real annotations (amateur_drawings/sample_data/real_dataset_medians.yaml;
    # torso = mid-shoulder to mid-hip), the ranges kept wide (tadpoles, candy corns and stick figures are in the
    # real set). Lengths are in torsos; amateur_drawings/synth/config.py (ProportionConfig) gives each number's
    # source. Values equal the defaults.
    schema_weights: {tadpole: 0.07, transitional: 0.05, conventional: 0.88}   # char1-3 are all conventional
    style_weights: {stick: 0.15, hollow: 0.55, solid: 0.3}                    # none of char1-3 is a stick figure
    arm_pose_weights: {down: 0.2, out: 0.55, up: 0.25}   # real shoulder angles 61-121 deg (char1, char2)
    proportions:
      arm_length: [0.56, 0.98]      # shoulder-wrist; real medians: upper arm 0.402 + forearm 0.423
      upper_arm_share: [0.43, 0.54]
      leg_length: [0.66, 1.1]       # hip-ankle; real medians: thigh 0.485 + shin 0.516
      shoulder_width: [0.41, 0.97]  # real median 0.753
      hip_width: [0.22, 0.62]       # real median 0.448
      head_radius: [0.42, 0.66]     # real median nose to left shoulder 0.943
  photo:
    image_long_side_px: 512
  label_noise:
    bbox_rate: 0.35     # paper: 35% of boxes modified by users
    mask_rate: 0.20     # 20% of masks
    keypoints_rate: 0.29  # 29% of skeletons
