# CMU motion capture database skeleton (ASF converted to BVH): Y up; LeftShoulder is the upper arm, LeftCollar the clavicle.
# bones: character joint -> [BVH joint at the bone's start, BVH joint at its end].
name: cmu1
up_axis: +y
root: Hips
bones:
  torso: [Hips, Chest2]
  neck: [Chest2, Head]
  left_shoulder: [Chest2, LeftShoulder]
  left_elbow: [LeftShoulder, LeftElbow]
  left_hand: [LeftElbow, LeftWrist]
  left_hip: [Hips, LeftHip]
  left_knee: [LeftHip, LeftKnee]
  left_foot: [LeftKnee, LeftAnkle]
  right_shoulder: [Chest2, RightShoulder]
  right_elbow: [RightShoulder, RightElbow]
  right_hand: [RightElbow, RightWrist]
  right_hip: [Hips, RightHip]
  right_knee: [RightHip, RightKnee]
  right_foot: [RightKnee, RightAnkle]
shoulders: [LeftShoulder, RightShoulder]
hips: [LeftHip, RightHip]
legs: [LeftHip, LeftKnee, LeftAnkle, RightHip, RightKnee, RightAnkle]
# One chain per limb, root first: the plane of each group is chosen by PCA of the limbs relative to their roots.
upper_limbs: [[LeftShoulder, LeftElbow, LeftWrist], [RightShoulder, RightElbow, RightWrist]]
lower_limbs: [[LeftHip, LeftKnee, LeftAnkle], [RightHip, RightKnee, RightAnkle]]
