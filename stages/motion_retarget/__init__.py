"""motion_retarget: human motion (BVH files or built-in procedural gaits) -> G1 reference
motion for the AMP discriminator, as Parquet (frames, quality) and MCAP (Foxglove).

Pipeline per clip (``retarget.retarget_clip``):
source -> keypoint trajectories (``keypoints.KeypointClip``) -> resample to 50 Hz ->
per-limb scaling to G1 proportions -> keypoint frames (orientations) -> contact
detection -> feet on the ground + stance pinning -> Pinocchio IK per frame ->
smoothing -> finite-difference velocities -> AMP state -> quality verdict.
"""
