# Skeleton profile for the CMU Graphics Lab Motion Capture BVH naming (the cgspeed
# conversions and their variants). The cgspeed release stores lengths in the ASF unit
# (0.0254/0.45 m), which "auto" recognises; other releases are in cm or m.
# keypoints: G1 keypoint -> BVH joint name, or a list of candidate names (the first present wins).
name: cmu
units: auto          # auto | m | cm | mm | inch | cmu_asf
up: auto             # auto | y | z
keypoints:
  pelvis: Hips
  left_hip: [LeftUpLeg, LeftHip]       # the end of the LHipJoint bone
  left_knee: [LeftLeg, LeftKnee]
  left_ankle: [LeftFoot, LeftAnkle]
  left_toe: [LeftToeBase, LeftToe]
  right_hip: [RightUpLeg, RightHip]
  right_knee: [RightLeg, RightKnee]
  right_ankle: [RightFoot, RightAnkle]
  right_toe: [RightToeBase, RightToe]
  torso: [Spine1, Chest, Spine]
  head: Head
  left_shoulder: [LeftArm, LeftUpperArm]
  left_elbow: [LeftForeArm, LeftElbow]
  left_wrist: [LeftHand, LeftWrist]
  left_hand: [LeftFingerBase, LeftHandIndex1, LeftHand_End]     # optional
  right_shoulder: [RightArm, RightUpperArm]
  right_elbow: [RightForeArm, RightElbow]
  right_wrist: [RightHand, RightWrist]
  right_hand: [RightFingerBase, RightHandIndex1, RightHand_End]  # optional
