# Medians of figure proportions over the real Amateur Drawings dataset (178,166 images; the annotations released
# with the paper), mined by a third party and quoted in issue 20. Torso = mid-shoulder to mid-hip; every value is
# in torso lengths. `amateur-drawings data compare amateur_drawings/sample_data/real_dataset_medians.yaml OTHER`
# compares a COCO file (a synthetic set, say) with them.
name: real dataset (178k annotations)
count: 178166
source: issue 20 (medians mined from the released Amateur Drawings annotations)
medians:
  upper_arm: 0.402
  forearm: 0.423
  thigh: 0.485
  shin: 0.516
  shoulder_width: 0.753
  hip_width: 0.448
  nose_to_left_shoulder: 0.943
