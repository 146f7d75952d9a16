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


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def shank_frames(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, heading_y: np.ndarray) -> np.ndarray:
    """[T, 3, 3] shank frames: z up the shank (ankle -> knee), y along the knee axis (left).

    The knee axis comes from the leg triangle; as the knee straightens it is ill-defined, so it
    blends into ``heading_y`` [T, 3] (the foot's own lateral axis) below ~12 deg of flexion.
    """
    a, b = hip - knee, ankle - knee
    cross = np.cross(b, a)                                   # left for a knee bending forward
    sin_k = np.linalg.norm(cross, axis=-1) / np.maximum(np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1),
                                                        1e-12)
    w = np.clip(sin_k / 0.2, 0.0, 1.0)[:, None]
    z = _normalize(-b)
    y = w * _normalize(cross) + (1.0 - w) * heading_y
    y = _normalize(y - (y * z).sum(-1, keepdims=True) * z)
    return np.stack([np.cross(y, z), y, z], axis=-1)


def clamp_foot_to_ankle(foot: np.ndarray, shank: np.ndarray, pitch_range: tuple[float, float],
                        roll_range: tuple[float, float]) -> np.ndarray:
    """[T, 3, 3] foot orientations the G1 ankle (pitch then roll on the shank) can take, nearest ``foot``.

    The sole normal of ``foot`` in the shank frame gives the pitch and roll the target asks for;
    both are clipped to the ranges and the foot is rebuilt on the shank (so its heading follows
    the knee plane: the G1 foot cannot yaw against its shank).
    """
    n = np.einsum("tji,tj->ti", shank, foot[:, :, 2])        # sole normal in the shank frame
    roll = np.clip(-np.arcsin(np.clip(n[:, 1], -1.0, 1.0)), *roll_range)
    pitch = np.clip(np.arctan2(n[:, 0], n[:, 2]), *pitch_range)
    cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    z = np.zeros_like(pitch)
    o = np.ones_like(pitch)
    ry = np.stack([np.stack([cp, z, sp], -1), np.stack([z, o, z], -1), np.stack([-sp, z, cp], -1)], -2)
    rx = np.stack([np.stack([o, z, z], -1), np.stack([z, cr, -sr], -1), np.stack([z, sr, cr], -1)], -2)
    return shank @ ry @ rx
