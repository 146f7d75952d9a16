"""Names of the things the G1 builders add, importable without MuJoCo or Pinocchio."""

from __future__ import annotations

FREE_JOINT = "floating_base"
"""MuJoCo free joint on the pelvis: qpos[0:7] = xyz + quat (w, x, y, z), qvel[0:6]."""
KEYFRAME = "default"
"""MuJoCo keyframe: default standing pose at DEFAULT_BASE_HEIGHT, ctrl = that pose."""
IMU_SITE = "imu"
"""Torso IMU site (torso_link, URDF imu_in_torso)."""
PELVIS_IMU_SITE = "pelvis_imu"
"""Pelvis IMU site (pelvis, URDF imu_in_pelvis)."""
CAMERA = "depth_camera"
"""Depth camera on torso_link: looks along its -z axis, +y up in the image, +x to the right."""
FOOT_SITES: tuple[str, str] = ("left_foot", "right_foot")
"""MuJoCo sites / Pinocchio frames at the sole centres (left, right)."""
HAND_SITES: tuple[str, str] = ("left_hand", "right_hand")
"""MuJoCo sites / Pinocchio frames at the rubber-hand origins (left, right)."""
FOOT_GEOMS: tuple[tuple[str, ...], tuple[str, ...]] = (
    tuple(f"left_foot{k}_collision" for k in range(1, 5)),
    tuple(f"right_foot{k}_collision" for k in range(1, 5)),
)
"""Contact-sphere geoms of each foot (left, right), at FOOT_SPHERE_CENTERS: heel +y, heel -y, toe +y, toe -y."""
FLOOR_GEOM = "floor"
"""Ground plane at z=0 when no terrain is given."""
TERRAIN_GEOM = "terrain"
"""Hfield geom (and hfield asset) when a terrain is given."""
GROUND_GROUP = 0
"""Geom group of the floor / terrain: cast terrain-only rays with geomgroup [1, 0, 0, 0, 0, 0]."""
VISUAL_GROUP = 2
"""Geom group of the URDF visual meshes (only with ``visual=True``)."""
ROBOT_COLLISION_GROUP = 3
"""Geom group of the robot's collision primitives."""
