"""Finite-difference velocities of a retargeted clip and its AMP states.

Joint velocities are central differences (one-sided at the ends). The base
linear velocity is the pelvis origin's world velocity rotated into the pelvis
frame; the base angular velocity is ``log(R_{t+1} R_{t-1}^T) / 2 dt`` (world),
rotated into the pelvis frame. Both match what the simulator reports for the
free joint in the base frame, which is what s_t holds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from shared.amp_state import amp_state


@dataclass
class ClipVelocities:
    """Per-frame derived quantities of a clip (all [T, ...], float64)."""

    joint_vel: np.ndarray
    """[T, 29] rad/s."""
    base_lin_vel: np.ndarray
    """[T, 3] m/s, base frame."""
    base_ang_vel: np.ndarray
    """[T, 3] rad/s, base frame."""
    projected_gravity: np.ndarray
    """[T, 3] unit gravity direction in the base frame."""


def clip_velocities(q: np.ndarray, fps: float) -> ClipVelocities:
    """Velocities of Pinocchio configurations q [T, 36] (quaternion x y z w) sampled at ``fps``."""
    T = q.shape[0]
    dt = 1.0 / fps
    rot = Rotation.from_quat(q[:, 3:7])          # scipy uses x y z w, like Pinocchio
    R = rot.as_matrix()                          # [T, 3, 3] base -> world
    joint_vel = np.gradient(q[:, 7:], dt, axis=0)
    v_world = np.gradient(q[:, :3], dt, axis=0)
    w_world = np.zeros((T, 3))
    if T >= 3:
        w_world[1:-1] = (rot[2:] * rot[:-2].inv()).as_rotvec() / (2 * dt)
    w_world[0] = (rot[1] * rot[0].inv()).as_rotvec() / dt
    w_world[-1] = (rot[-1] * rot[-2].inv()).as_rotvec() / dt
    to_base = np.transpose(R, (0, 2, 1))
    return ClipVelocities(
        joint_vel=joint_vel,
        base_lin_vel=np.einsum("tij,tj->ti", to_base, v_world),
        base_ang_vel=np.einsum("tij,tj->ti", to_base, w_world),
        projected_gravity=np.einsum("tij,j->ti", to_base, [0.0, 0.0, -1.0]),
    )


def clip_amp_states(q: np.ndarray, vel: ClipVelocities, default_joint_pos: np.ndarray) -> np.ndarray:
    """[T, 67] AMP states (shared.amp_state layout and scaling) of a clip."""
    return amp_state(vel.projected_gravity, q[:, 7:] - default_joint_pos, vel.joint_vel, vel.base_lin_vel,
                     vel.base_ang_vel)
