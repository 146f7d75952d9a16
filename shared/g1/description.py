"""What the G1 is: joint order and limits, default pose, named bodies, sensor frames, timing.

Everything geometric is read from the URDF (``urdf_path()``); only the default pose
(mjlab's "knees bent"), the camera's field of view and the control timing are set here.
All arrays are read-only; copy before editing (``DEFAULT_JOINT_POS.copy()``).
"""

from __future__ import annotations

import re

import numpy as np

from shared.g1.urdf import UrdfRobot, link_pose, parse_urdf, urdf_path


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


URDF: UrdfRobot = parse_urdf(urdf_path())
"""The parsed URDF (joints, link masses, collision spheres)."""

JOINT_NAMES: tuple[str, ...] = URDF.actuated
"""The 29 actuated joints in URDF order = Pinocchio order = Unitree SDK motor order 0..28."""
NUM_JOINTS: int = len(JOINT_NAMES)
"""29."""
if NUM_JOINTS != 29:
    raise ValueError(f"{urdf_path()}: expected 29 revolute joints, found {NUM_JOINTS}")
JOINT_INDEX: dict[str, int] = {n: i for i, n in enumerate(JOINT_NAMES)}
"""Joint name -> index into any [29] joint array."""

JOINT_LOWER: np.ndarray = _frozen([URDF.joints[n].lower for n in JOINT_NAMES])
"""[29] URDF lower position limits (rad)."""
JOINT_UPPER: np.ndarray = _frozen([URDF.joints[n].upper for n in JOINT_NAMES])
"""[29] URDF upper position limits (rad)."""
JOINT_VELOCITY_LIMIT: np.ndarray = _frozen([URDF.joints[n].velocity for n in JOINT_NAMES])
"""[29] URDF velocity limits (rad/s)."""
URDF_EFFORT_LIMIT: np.ndarray = _frozen([URDF.joints[n].effort for n in JOINT_NAMES])
"""[29] URDF effort limits (N*m): the joint torque limits everywhere (``ACTUATORS.effort_limit``)."""

SOFT_LIMIT_FACTOR: float = 0.9
"""Soft joint limits keep this share of the range, centred on its middle."""


def scaled_joint_range(factor: float) -> tuple[np.ndarray, np.ndarray]:
    """[29] lower and upper limits with each range scaled by ``factor`` about its middle (rad)."""
    mid, half = (JOINT_LOWER + JOINT_UPPER) / 2, (JOINT_UPPER - JOINT_LOWER) / 2
    return mid - factor * half, mid + factor * half


SOFT_JOINT_LOWER: np.ndarray = _frozen(scaled_joint_range(SOFT_LIMIT_FACTOR)[0])
"""[29] soft lower limits (rad)."""
SOFT_JOINT_UPPER: np.ndarray = _frozen(scaled_joint_range(SOFT_LIMIT_FACTOR)[1])
"""[29] soft upper limits (rad)."""


def joint_array(values: dict[str, float], default: float = 0.0) -> np.ndarray:
    """[29] array in JOINT_NAMES order from a name -> value mapping; unknown names raise KeyError."""
    unknown = sorted(set(values) - set(JOINT_NAMES))
    if unknown:
        raise KeyError(f"unknown G1 joint name(s): {unknown}")
    return np.array([values.get(n, default) for n in JOINT_NAMES], dtype=np.float64)


def select_joints(patterns: list[str] | tuple[str, ...], key: str = "joints") -> tuple[int, ...]:
    """Indices (JOINT_NAMES order) of the joints whose names fully match any of ``patterns`` (regexes);
    a pattern that matches no joint raises ValueError naming ``key`` and the pattern."""
    chosen: set[int] = set()
    for pat in patterns:
        try:
            rx = re.compile(pat)
        except re.error as e:
            raise ValueError(f"{key}: {pat!r} is not a valid regex ({e})") from None
        hits = {i for i, n in enumerate(JOINT_NAMES) if rx.fullmatch(n)}
        if not hits:
            raise ValueError(f"{key}: {pat!r} matches no G1 joint (names like {JOINT_NAMES[0]!r})")
        chosen |= hits
    return tuple(sorted(chosen))


DEFAULT_POSE: dict[str, float] = {
    "left_hip_pitch_joint": -0.312, "right_hip_pitch_joint": -0.312,
    "left_knee_joint": 0.669, "right_knee_joint": 0.669,
    "left_ankle_pitch_joint": -0.363, "right_ankle_pitch_joint": -0.363,
    "left_shoulder_pitch_joint": 0.2, "right_shoulder_pitch_joint": 0.2,
    "left_shoulder_roll_joint": 0.2, "right_shoulder_roll_joint": -0.2,
    "left_elbow_joint": 0.6, "right_elbow_joint": 0.6,
}
"""mjlab's G1 "knees bent" standing pose; joints not listed are 0."""
DEFAULT_JOINT_POS: np.ndarray = _frozen(joint_array(DEFAULT_POSE))
"""[29] default standing joint positions (rad)."""

PELVIS_BODY = "pelvis"
"""The floating base body."""
TORSO_BODY = "torso_link"
"""Carries the IMU and the depth camera; its ground contact ends an episode."""
FOOT_BODIES: tuple[str, str] = ("left_ankle_roll_link", "right_ankle_roll_link")
"""Foot bodies (left, right)."""
HAND_BODIES: tuple[str, str] = ("left_wrist_yaw_link", "right_wrist_yaw_link")
"""Last moving link of each arm (left, right); the rubber hands are fixed to them."""
HAND_LINKS: tuple[str, str] = ("left_rubber_hand", "right_rubber_hand")
"""URDF hand links, fused into HAND_BODIES by MuJoCo; their origins are the hand sites."""

FOOT_SPHERE_CENTERS: np.ndarray = _frozen([s.center for s in URDF.spheres if s.link == FOOT_BODIES[0]])
"""[4, 3] foot contact sphere centres in the foot (ankle-roll) frame, from the URDF (same both feet)."""
FOOT_SPHERE_RADIUS: float = float(next(s.radius for s in URDF.spheres if s.link == FOOT_BODIES[0]))
"""Foot contact sphere radius (m), from the URDF."""
_right = np.array([s.center for s in URDF.spheres if s.link == FOOT_BODIES[1]])
if FOOT_SPHERE_CENTERS.shape != (4, 3) or _right.shape != (4, 3) or not np.allclose(
        np.sort(_right, axis=0), np.sort(FOOT_SPHERE_CENTERS, axis=0)):
    raise ValueError(f"{urdf_path()}: expected 4 matching collision spheres on each foot")
FOOT_SOLE_OFFSET: np.ndarray = _frozen([FOOT_SPHERE_CENTERS[:, 0].mean(), 0.0,
                                        FOOT_SPHERE_CENTERS[:, 2].min() - FOOT_SPHERE_RADIUS])
"""[3] sole centre in the foot frame: mid heel-to-toe, on the bottom of the contact spheres."""


def _fixed_offset(joint: str) -> tuple[str, np.ndarray, np.ndarray]:
    j = URDF.joints[joint]
    if j.type != "fixed":
        raise ValueError(f"{urdf_path()}: joint {joint!r} should be fixed")
    return j.parent, _frozen(j.xyz), _frozen(j.rpy)


_, IMU_POS, _ = _fixed_offset("imu_in_torso_joint")
"""[3] torso IMU position in torso_link (URDF imu_in_torso)."""
_, PELVIS_IMU_POS, _ = _fixed_offset("imu_in_pelvis_joint")
"""[3] pelvis IMU position in pelvis (URDF imu_in_pelvis)."""
_, CAMERA_POS, CAMERA_RPY = _fixed_offset("d435_joint")
"""Depth camera (RealSense D435) position [3] and rpy [3] in torso_link; x forward, pitched down."""
HAND_OFFSETS: tuple[np.ndarray, np.ndarray] = (_fixed_offset("left_hand_palm_joint")[1],
                                               _fixed_offset("right_hand_palm_joint")[1])
"""[3] rubber-hand origin in each HAND_BODIES frame (left, right)."""
CAMERA_FOVY_DEG: float = 58.3
"""Vertical field of view of the depth camera (deg)."""
CAMERA_RESOLUTION: tuple[int, int] = (64, 36)
"""(width, height) of the ray-cast depth image before cropping; gives a 89.5 deg horizontal FOV."""

SIM_DT: float = 0.005
"""Physics step (s): 200 Hz."""
DECIMATION: int = 4
"""Physics steps per policy step."""
CONTROL_DT: float = SIM_DT * DECIMATION
"""Policy step (s): 50 Hz."""


def _default_base_height() -> float:
    """Pelvis height that puts the lowest foot sphere of the default pose on z=0 (pelvis level)."""
    pose = dict(zip(JOINT_NAMES, DEFAULT_JOINT_POS, strict=True))
    lowest = np.inf
    for foot in FOOT_BODIES:
        rot, pos = link_pose(URDF, foot, pose)
        lowest = min(lowest, float((pos + FOOT_SPHERE_CENTERS @ rot.T)[:, 2].min()))
    return -(lowest - FOOT_SPHERE_RADIUS)


DEFAULT_BASE_HEIGHT: float = _default_base_height()
"""Pelvis z (m) for the default pose, pelvis level, foot contact spheres just touching z=0."""
