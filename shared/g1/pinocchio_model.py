"""The G1 as a Pinocchio model with a free flyer, plus qpos conversions to and from MuJoCo.

Pinocchio configuration q [36] = [base xyz (3), base quaternion x y z w (4), 29 joints
in JOINT_NAMES order]; velocity v [35] = [base linear (3), base angular (3), 29 joints],
base velocities in the base (pelvis) frame. MuJoCo's qpos differs only in the
quaternion order (w x y z); its qvel base linear part is in the world frame.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from shared.g1.description import (
    FOOT_BODIES,
    FOOT_SOLE_OFFSET,
    HAND_LINKS,
    JOINT_NAMES,
)
from shared.g1.names import FOOT_SITES, HAND_SITES
from shared.g1.urdf import urdf_path

if TYPE_CHECKING:
    import pinocchio

FOOT_FRAMES: tuple[str, str] = FOOT_SITES
"""Pinocchio OP frames at the sole centres (same place as the MuJoCo sites of that name)."""
HAND_FRAMES: tuple[str, str] = HAND_SITES
"""Pinocchio OP frames at the rubber-hand origins (same place as the MuJoCo sites of that name)."""


def build_pinocchio_model() -> pinocchio.Model:
    """G1 with a free flyer (nq 36, nv 35); q = [xyz, quat xyzw, 29 joints]; adds foot/hand frames."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(urdf_path()), pin.JointModelFreeFlyer())
    names = tuple(model.names[2:])  # [0] universe, [1] the free flyer
    if names != JOINT_NAMES:
        raise ValueError(f"{urdf_path()}: Pinocchio joint order {names} differs from JOINT_NAMES")
    for frame, body, offset in ((FOOT_FRAMES[0], FOOT_BODIES[0], FOOT_SOLE_OFFSET),
                                (FOOT_FRAMES[1], FOOT_BODIES[1], FOOT_SOLE_OFFSET),
                                (HAND_FRAMES[0], HAND_LINKS[0], np.zeros(3)),
                                (HAND_FRAMES[1], HAND_LINKS[1], np.zeros(3))):
        parent_id = model.getFrameId(body)
        parent = model.frames[parent_id]
        placement = parent.placement * pin.SE3(np.eye(3), np.asarray(offset, dtype=np.float64))
        model.addFrame(pin.Frame(frame, parent.parentJoint, parent_id, placement, pin.FrameType.OP_FRAME))
    return model


def mujoco_qpos_to_pinocchio(qpos: np.ndarray) -> np.ndarray:
    """[..., 36] MuJoCo qpos (quat wxyz) -> Pinocchio q (quat xyzw)."""
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.shape[-1] != 36:
        raise ValueError(f"qpos: expected last dim 36, got shape {qpos.shape}")
    q = qpos.copy()
    q[..., 3:6], q[..., 6] = qpos[..., 4:7], qpos[..., 3]
    return q


def pinocchio_q_to_mujoco(q: np.ndarray) -> np.ndarray:
    """[..., 36] Pinocchio q (quat xyzw) -> MuJoCo qpos (quat wxyz)."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1] != 36:
        raise ValueError(f"q: expected last dim 36, got shape {q.shape}")
    qpos = q.copy()
    qpos[..., 3], qpos[..., 4:7] = q[..., 6], q[..., 3:6]
    return qpos
