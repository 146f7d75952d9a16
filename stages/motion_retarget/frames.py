"""Orientation targets derived from keypoint positions, for sources that give positions only.

Each frame follows the G1 body convention (x forward, y left, z up; identity when
standing upright facing +x, which is the G1's zero pose for pelvis, torso and feet):

- pelvis: y along right hip -> left hip, z toward the chest keypoint, x = y x z;
- torso: y along right shoulder -> left shoulder, z from the chest keypoint toward the shoulder
  line (the upper trunk, which is what the G1 torso link above the waist joints is);
- foot: yaw from the ankle -> toe direction, pitch = change of the ankle -> toe
  elevation from its rest value (the median during contact, when the foot is flat),
  no roll (human feet barely roll, and the G1 ankle roll range is +-0.26 rad).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from stages.motion_retarget.keypoints import KP


def _frame_from_y_up(y: np.ndarray, up: np.ndarray) -> np.ndarray:
    """[T, 3, 3] rotations with columns (x, y, z): y given, z as close to ``up`` as possible."""
    y = y / np.linalg.norm(y, axis=-1, keepdims=True)
    x = np.cross(y, up)
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=-1)


def pelvis_frame(p: np.ndarray) -> np.ndarray:
    """[T, 3, 3] keypoint frame of the pelvis: y right hip -> left hip, z toward the chest."""
    return _frame_from_y_up(p[:, KP["left_hip"]] - p[:, KP["right_hip"]], p[:, KP["torso"]] - p[:, KP["pelvis"]])


def torso_frame(p: np.ndarray) -> np.ndarray:
    """[T, 3, 3] keypoint frame of the upper trunk: y right -> left shoulder, z chest -> shoulder line."""
    mid = 0.5 * (p[:, KP["left_shoulder"]] + p[:, KP["right_shoulder"]])
    return _frame_from_y_up(p[:, KP["left_shoulder"]] - p[:, KP["right_shoulder"]], mid - p[:, KP["torso"]])


@lru_cache(maxsize=1)
def _g1_zero_pose_frames() -> tuple[np.ndarray, np.ndarray]:
    """The keypoint frames of the G1 at its URDF zero pose, where pelvis and torso bodies are identity."""
    from stages.motion_retarget.g1_sites import site_positions

    q = np.zeros(36)
    q[6] = 1.0
    p = site_positions(q)[None]
    return pelvis_frame(p)[0], torso_frame(p)[0]


def pelvis_rotation(p: np.ndarray) -> np.ndarray:
    """[T, 3, 3] pelvis body orientation (G1 convention) from keypoints [T, K, 3]."""
    return pelvis_frame(p) @ _g1_zero_pose_frames()[0].T


def torso_rotation(p: np.ndarray) -> np.ndarray:
    """[T, 3, 3] torso body orientation (G1 convention) from keypoints [T, K, 3].

    The keypoint frames are corrected by their value at the G1 zero pose (the chest and
    shoulder sites are not exactly above each other), so G1 keypoints give the G1's exact
    body orientations.
    """
    return torso_frame(p) @ _g1_zero_pose_frames()[1].T


def foot_yaw_elevation(p: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
    """Heading [T] and elevation [T] (rad, toe above ankle > 0) of the ankle -> toe vector."""
    v = p[:, KP[f"{side}_toe"]] - p[:, KP[f"{side}_ankle"]]
    return np.arctan2(v[:, 1], v[:, 0]), np.arctan2(v[:, 2], np.hypot(v[:, 0], v[:, 1]))


def yaw_pitch_matrix(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """[T, 3, 3] Rz(yaw) Ry(pitch); pitch > 0 tips the toe down."""
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    z = np.zeros_like(yaw)
    return np.stack([np.stack([cy * cp, -sy, cy * sp], -1),
                     np.stack([sy * cp, cy, sy * sp], -1),
                     np.stack([-sp, z, cp], -1)], axis=-2)
