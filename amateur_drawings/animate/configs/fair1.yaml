# The fair1 clips (AnimatedDrawings' motion capture): Z up, Mixamo-like joint names.
# bones: character joint -> [BVH joint at the bone's start, BVH joint at its end].
name: fair1
up_axis: +z
root: Hips
bones:
  torso: [Hips, Spine3]
  neck: [Spine3, Head]
  left_shoulder: [Spine3, LeftArm]
  left_elbow: [LeftArm, LeftForeArm]
  left_hand: [LeftForeArm, LeftHand]
  left_hip: [Hips, LeftUpLeg]
  left_knee: [LeftUpLeg, LeftLeg]
  left_foot: [LeftLeg, LeftFoot]
  right_shoulder: [Spine3, RightArm]
  right_elbow: [RightArm, RightForeArm]
  right_hand: [RightForeArm, RightHand]
  right_hip: [Hips, RightUpLeg]
  right_knee: [RightUpLeg, RightLeg]
  right_foot: [RightLeg, RightFoot]
shoulders: [LeftArm, RightArm]
hips: [LeftUpLeg, RightUpLeg]
legs: [LeftUpLeg, LeftLeg, LeftFoot, RightUpLeg, RightLeg, RightFoot]
# One chain per limb, root first: the plane of each group is chosen by PCA of the limbs relative to their roots.
upper_limbs: [[LeftArm, LeftForeArm, LeftHand], [RightArm, RightForeArm, RightHand]]
lower_limbs: [[LeftUpLeg, LeftLeg, LeftFoot], [RightUpLeg, RightLeg, RightFoot]]
