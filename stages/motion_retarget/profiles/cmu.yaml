# Skeleton profile for the CMU Graphics Lab Motion Capture BVH namings: the cgspeed
# MotionBuilder-friendly release (LeftArm/LeftForeArm/LeftHand, clavicle LeftShoulder) and the
# 3dsMax-friendly one (LeftShoulder/LeftElbow/LeftWrist, clavicle LeftCollar). The cgspeed
# releases store lengths in the ASF unit (0.0254/0.45 m), which "auto" recognises; others use cm or m.
# keypoints: G1 keypoint -> BVH joint name, or a list of candidate names. Limb keypoints take the
# candidate nearest above the next keypoint's joint in the hierarchy (so LeftShoulder is the shoulder
# only where it is the elbow's parent); other keypoints take the first candidate present.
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
  torso: [Spine1, Chest2, Chest, Spine]
  head: Head
  left_shoulder: [LeftArm, LeftUpperArm, LeftShoulder]
  left_elbow: [LeftForeArm, LeftElbow]
  left_wrist: [LeftHand, LeftWrist]
  left_hand: [LeftFingerBase, LeftHandIndex1, LFingers, LeftHand_End]     # optional
  right_shoulder: [RightArm, RightUpperArm, RightShoulder]
  right_elbow: [RightForeArm, RightElbow]
  right_wrist: [RightHand, RightWrist]
  right_hand: [RightFingerBase, RightHandIndex1, RFingers, RightHand_End]  # optional
