# Skeleton profile for the LAFAN1 naming (Ubisoft La Forge Animation Dataset, BVH in cm, Y up).
# keypoints: G1 keypoint -> BVH joint name, or a list of candidate names (the first present wins).
# Joint positions are joint centres; "<Joint>_End" names the End Site below <Joint>.
name: lafan1
units: auto          # auto | m | cm | mm | inch | cmu_asf
up: auto             # auto | y | z
keypoints:
  pelvis: Hips
  left_hip: LeftUpLeg
  left_knee: LeftLeg
  left_ankle: LeftFoot
  left_toe: LeftToe
  right_hip: RightUpLeg
  right_knee: RightLeg
  right_ankle: RightFoot
  right_toe: RightToe
  torso: Spine2
  head: Head
  left_shoulder: LeftArm
  left_elbow: LeftForeArm
  left_wrist: LeftHand
  left_hand: [LeftHand_End]        # optional
  right_shoulder: RightArm
  right_elbow: RightForeArm
  right_wrist: RightHand
  right_hand: [RightHand_End]      # optional
