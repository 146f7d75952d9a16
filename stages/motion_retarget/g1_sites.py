"""Where each keypoint sits on the G1: a body, a point in that body, and (for some) the body
whose orientation the keypoint's orientation targets.

Choice of points: a keypoint is matched by position after per-limb scaling, which
keeps segment *lengths* from the G1; so each point is chosen where the G1's segment
length barely changes with the joint angles. The G1's hip (and shoulder) axes do not
meet in one point, so the hip and shoulder keypoints are the body-fixed points whose
distance to the knee (elbow) varies least over the joint ranges (found by a least-
squares fit over random hip/shoulder angles: 0.45 mm and 1.4 mm standard deviation;
``tests/test_motion_retarget.py`` checks it). Knee, ankle (pitch), elbow and wrist
(pitch) are joint origins that lie on the previous segment's axes.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from stages.motion_retarget.keypoints import KEYPOINTS, ORIENTED_KEYPOINTS


@dataclass(frozen=True)
class Site:
    """A keypoint on the G1."""

    body: str
    """Pinocchio frame (URDF link) the point is fixed to."""
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Point in that frame (m)."""
    rot_body: str | None = None
    """Frame whose orientation an orientation target of this keypoint sets."""


_HIP = (0.0, 0.1137, -0.1027)      # on the hip-pitch axis (pelvis frame)
_SHOULDER = (0.0046, 0.1316, 0.2556)  # torso frame


def _mirror(v: tuple[float, float, float]) -> tuple[float, float, float]:
    return (v[0], -v[1], v[2])


SITES: dict[str, Site] = {
    "pelvis": Site("pelvis", (0.0, 0.0, _HIP[2]), rot_body="pelvis"),   # hip centre
    "left_hip": Site("pelvis", _HIP),
    "right_hip": Site("pelvis", _mirror(_HIP)),
    "left_knee": Site("left_knee_link"),
    "right_knee": Site("right_knee_link"),
    "left_ankle": Site("left_ankle_pitch_link", rot_body="left_ankle_roll_link"),
    "right_ankle": Site("right_ankle_pitch_link", rot_body="right_ankle_roll_link"),
    "left_toe": Site("left_ankle_roll_link", (0.12, 0.0, -0.03)),       # front contact spheres' centre line
    "right_toe": Site("right_ankle_roll_link", (0.12, 0.0, -0.03)),
    "torso": Site("torso_link", (0.0, 0.0, 0.15), rot_body="torso_link"),  # chest
    "head": Site("torso_link", (0.0, 0.0, 0.38)),                        # skull base, below the lidar
    "left_shoulder": Site("torso_link", _SHOULDER),
    "right_shoulder": Site("torso_link", _mirror(_SHOULDER)),
    "left_elbow": Site("left_elbow_link"),
    "right_elbow": Site("right_elbow_link"),
    "left_wrist": Site("left_wrist_pitch_link", rot_body="left_wrist_yaw_link"),
    "right_wrist": Site("right_wrist_pitch_link", rot_body="right_wrist_yaw_link"),
    "left_hand": Site("left_rubber_hand"),
    "right_hand": Site("right_rubber_hand"),
}
"""Keypoint -> G1 site, for every name in ``KEYPOINTS``."""

assert tuple(SITES) == KEYPOINTS or set(SITES) == set(KEYPOINTS)
assert all(SITES[k].rot_body for k in ORIENTED_KEYPOINTS)

@dataclass(frozen=True)
class G1Kinematics:
    """The Pinocchio model plus each keypoint's parent joint and point in that joint's frame."""

    model: object
    """pinocchio.Model (free flyer, nq 36, nv 35)."""
    joint_of: np.ndarray
    """[K] parent joint id of each keypoint's position site."""
    local_point: np.ndarray
    """[K, 3] keypoint position in its parent joint's frame."""
    rot_joint: dict[str, int]
    """Oriented keypoint -> parent joint id of its rot_body."""
    rot_local: dict[str, np.ndarray]
    """Oriented keypoint -> [3, 3] rot_body orientation in that joint's frame."""
    frame_ids: dict[str, int]
    """Site body name -> Pinocchio frame id."""
    ankle_sole_height: float
    """Height of the ankle keypoint above the sole with the foot flat (m)."""
    toe_sole_height: float
    """Height of the toe keypoint above the sole with the foot flat (m)."""


@lru_cache(maxsize=1)
def g1_kinematics() -> G1Kinematics:
    """Build (once) the G1 Pinocchio model and the keypoint attachment table."""
    import pinocchio as pin

    from shared.g1 import build_pinocchio_model

    model = build_pinocchio_model()
    joint_of, local = [], []
    frame_ids: dict[str, int] = {}
    for k in KEYPOINTS:
        s = SITES[k]
        if not model.existFrame(s.body):
            raise ValueError(f"G1 site for {k!r}: no frame {s.body!r} in the Pinocchio model")
        fid = model.getFrameId(s.body)
        frame_ids[s.body] = fid
        f = model.frames[fid]
        joint_of.append(f.parentJoint)
        local.append(f.placement.act(np.asarray(s.offset, dtype=np.float64)))
    rot_joint, rot_local = {}, {}
    for k in ORIENTED_KEYPOINTS:
        fid = model.getFrameId(SITES[k].rot_body)
        frame_ids[SITES[k].rot_body] = fid
        rot_joint[k] = model.frames[fid].parentJoint
        rot_local[k] = np.array(model.frames[fid].placement.rotation)
    # Sole heights from the URDF zero pose, where the feet are flat (identity orientation).
    from shared.g1 import FOOT_SOLE_OFFSET

    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    foot = data.oMf[model.getFrameId(SITES["left_toe"].body)]
    if not np.allclose(foot.rotation, np.eye(3)):
        raise ValueError("G1 sites: the foot is not flat at the zero pose; sole heights would be wrong")
    sole_z = foot.translation[2] + FOOT_SOLE_OFFSET[2]
    def z_of(k: str) -> float:
        j = joint_of[KEYPOINTS.index(k)]
        return float((data.oMi[j].act(local[KEYPOINTS.index(k)]))[2])
    return G1Kinematics(model=model, joint_of=np.array(joint_of), local_point=np.array(local),
                        rot_joint=rot_joint, rot_local=rot_local, frame_ids=frame_ids,
                        ankle_sole_height=z_of("left_ankle") - sole_z, toe_sole_height=z_of("left_toe") - sole_z)


def default_q() -> np.ndarray:
    """[36] Pinocchio q of the default standing pose, feet on z = 0."""
    from shared.g1 import DEFAULT_BASE_HEIGHT, DEFAULT_JOINT_POS

    q = np.zeros(36)
    q[2] = DEFAULT_BASE_HEIGHT
    q[6] = 1.0
    q[7:] = DEFAULT_JOINT_POS
    return q


def site_positions(q: np.ndarray) -> np.ndarray:
    """[T, K, 3] keypoint site positions for configurations q [T, 36] (or [36] -> [K, 3])."""
    import pinocchio as pin

    kin = g1_kinematics()
    model = kin.model
    data = model.createData()
    qs = np.atleast_2d(q)
    out = np.zeros((len(qs), len(KEYPOINTS), 3))
    for t, qt in enumerate(qs):
        pin.forwardKinematics(model, data, qt)
        for k in range(len(KEYPOINTS)):
            M = data.oMi[int(kin.joint_of[k])]
            out[t, k] = M.rotation @ kin.local_point[k] + M.translation
    return out if np.ndim(q) == 2 else out[0]


def site_rotations(q: np.ndarray) -> dict[str, np.ndarray]:
    """Oriented keypoint -> [T, 3, 3] orientation of its rot_body for q [T, 36]."""
    import pinocchio as pin

    kin = g1_kinematics()
    model = kin.model
    data = model.createData()
    qs = np.atleast_2d(q)
    out = {k: np.zeros((len(qs), 3, 3)) for k in ORIENTED_KEYPOINTS}
    for t, qt in enumerate(qs):
        pin.forwardKinematics(model, data, qt)
        for k in ORIENTED_KEYPOINTS:
            out[k][t] = data.oMi[kin.rot_joint[k]].rotation @ kin.rot_local[k]
    return out


def body_poses(q: np.ndarray, bodies: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """World poses of named Pinocchio frames for q [T, 36]: positions [T, N, 3], rotations [T, N, 3, 3]."""
    import pinocchio as pin

    model = g1_kinematics().model
    data = model.createData()
    ids = []
    for b in bodies:
        if not model.existFrame(b):
            raise ValueError(f"G1: no frame named {b!r}")
        ids.append(model.getFrameId(b))
    qs = np.atleast_2d(q)
    pos = np.zeros((len(qs), len(ids), 3))
    rot = np.zeros((len(qs), len(ids), 3, 3))
    for t, qt in enumerate(qs):
        pin.framesForwardKinematics(model, data, qt)
        for n, f in enumerate(ids):
            M = data.oMf[f]
            pos[t, n] = M.translation
            rot[t, n] = M.rotation
    return pos, rot


def link_names() -> tuple[str, ...]:
    """Every URDF link (Pinocchio BODY frame) of the G1, in model order."""
    import pinocchio as pin

    model = g1_kinematics().model
    return tuple(f.name for f in model.frames if f.type == pin.FrameType.BODY)
