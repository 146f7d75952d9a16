"""The G1 actuator table, derived from motor data (mjlab / BeyondMimic style).

Armature is the reflected rotor inertia of each motor's two-stage planetary
gearbox; the PD gains follow from it as a second-order system with natural
frequency ``NATURAL_FREQ`` and damping ratio ``DAMPING_RATIO``:

    Kp = armature * w^2,   Kd = 2 * zeta * armature * w,   action_scale = 0.25 * effort / Kp.

Ankles and waist roll/pitch are driven through a linkage by two 5020 motors; as in
mjlab they count as one joint with twice the armature of a 5020.

Torque limits are the joint limits of Unitree's own hardware description (the g1_description
URDF, upstream unitreerobotics/unitree_ros, shipped by example-robot-data): 35 N*m for the
linkage-driven ankle and waist roll/pitch joints, where mjlab's 2 x 25 N*m (two 5020 peaks)
would let the simulated robot push 43% harder than the real joint may. Every other joint's
URDF limit equals its motor's peak. The one table feeds the MuJoCo model (forcerange), the
action scale, the ONNX metadata and the deploy bundle, so sim and robot use one number.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from shared.g1.description import JOINT_NAMES, URDF_EFFORT_LIMIT

NATURAL_FREQ: float = 2 * math.pi * 10.0
"""w (rad/s): 10 Hz closed-loop natural frequency."""
DAMPING_RATIO: float = 2.0
"""zeta: over-damped on purpose, as in mjlab."""
ACTION_SCALE_FACTOR: float = 0.25
"""action_scale = ACTION_SCALE_FACTOR * effort / Kp."""


def reflected_inertia(rotor_inertia: tuple[float, float, float], gears: tuple[float, float, float]) -> float:
    """Armature (kg*m^2) of a two-stage planetary: J0*(N1*N2)^2 + J1*N2^2 + J2."""
    if gears[0] != 1:
        raise ValueError(f"gears: the first stage is the rotor and must be 1, got {gears[0]}")
    return rotor_inertia[0] * (gears[1] * gears[2]) ** 2 + rotor_inertia[1] * gears[2] ** 2 + rotor_inertia[2]


@dataclass(frozen=True)
class Motor:
    """One Unitree joint motor class."""

    name: str
    """Motor class, e.g. "7520-22"."""
    rotor_inertia: tuple[float, float, float]
    """Inertia of rotor, planet carrier and output stage (kg*m^2)."""
    gears: tuple[float, float, float]
    """Stage ratios (1, N1, N2)."""
    effort_limit: float
    """Peak output torque of one motor (N*m)."""
    count: int = 1
    """Motors acting on the joint (2 for the parallel-linkage ankles and waist)."""

    @property
    def armature(self) -> float:
        """Reflected inertia at the joint (kg*m^2)."""
        return self.count * reflected_inertia(self.rotor_inertia, self.gears)

    @property
    def effort(self) -> float:
        """Joint torque limit (N*m)."""
        return self.count * self.effort_limit

    @property
    def kp(self) -> float:
        """Position gain (N*m/rad)."""
        return self.armature * NATURAL_FREQ**2

    @property
    def kd(self) -> float:
        """Velocity gain (N*m*s/rad)."""
        return 2.0 * DAMPING_RATIO * self.armature * NATURAL_FREQ


_M5020 = Motor("5020", (0.139e-4, 0.017e-4, 0.169e-4), (1, 1 + 46 / 18, 1 + 56 / 16), 25.0)
MOTORS: dict[str, Motor] = {
    "7520-14": Motor("7520-14", (0.489e-4, 0.098e-4, 0.533e-4), (1, 4.5, 1 + 48 / 22), 88.0),
    "7520-22": Motor("7520-22", (0.489e-4, 0.109e-4, 0.738e-4), (1, 4.5, 5), 139.0),
    "2x5020": Motor("2x5020", _M5020.rotor_inertia, _M5020.gears, _M5020.effort_limit, count=2),
    "5020": _M5020,
    "4010": Motor("4010", (0.068e-4, 0.0, 0.0), (1, 5, 5), 5.0),
}
"""Motor classes by name (Unitree rotor inertias and gear ratios, as used by mjlab)."""

JOINT_MOTOR_PATTERNS: tuple[tuple[str, str], ...] = (
    (r"(left|right)_hip_pitch_joint|(left|right)_hip_yaw_joint|waist_yaw_joint", "7520-14"),
    (r"(left|right)_hip_roll_joint|(left|right)_knee_joint", "7520-22"),
    (r"(left|right)_ankle_(pitch|roll)_joint|waist_(roll|pitch)_joint", "2x5020"),
    (r"(left|right)_(shoulder_(pitch|roll|yaw)|elbow|wrist_roll)_joint", "5020"),
    (r"(left|right)_wrist_(pitch|yaw)_joint", "4010"),
)
"""(full-match regex on the joint name, motor class)."""


def motor_for_joint(joint: str) -> Motor:
    """The motor driving ``joint``; raises KeyError naming the joint if none or several match."""
    hits = [m for pat, m in JOINT_MOTOR_PATTERNS if re.fullmatch(pat, joint)]
    if len(hits) != 1:
        raise KeyError(f"joint {joint!r}: matches {len(hits)} motor patterns, expected exactly 1")
    return MOTORS[hits[0]]


@dataclass(frozen=True)
class ActuatorTable:
    """Per-joint actuator parameters, [29] arrays in JOINT_NAMES order."""

    joint_names: tuple[str, ...]
    """Joint order of every array."""
    motor: tuple[str, ...]
    """Motor class per joint."""
    armature: np.ndarray
    """[29] reflected inertia (kg*m^2)."""
    kp: np.ndarray
    """[29] position gain (N*m/rad)."""
    kd: np.ndarray
    """[29] velocity gain (N*m*s/rad)."""
    effort_limit: np.ndarray
    """[29] torque limit (N*m)."""
    action_scale: np.ndarray
    """[29] rad per unit action: target = default + action_scale * action."""

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        if len(self.motor) != n:
            raise ValueError(f"motor: expected {n} entries, got {len(self.motor)}")
        for key in ("armature", "kp", "kd", "effort_limit", "action_scale"):
            a = np.array(getattr(self, key), dtype=np.float64)
            if a.shape != (n,):
                raise ValueError(f"{key}: expected shape ({n},), got {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, key, a)

    def index(self, joint: str) -> int:
        """Row of ``joint``; KeyError names it if unknown."""
        try:
            return self.joint_names.index(joint)
        except ValueError:
            raise KeyError(f"joint {joint!r}: not in the actuator table") from None


def build_actuator_table(joint_names: tuple[str, ...] = JOINT_NAMES) -> ActuatorTable:
    """Derive the table for ``joint_names`` from the motor classes."""
    motors = [motor_for_joint(n) for n in joint_names]
    kp = np.array([m.kp for m in motors])
    effort = np.array([float(URDF_EFFORT_LIMIT[JOINT_NAMES.index(n)]) for n in joint_names])
    over = [n for n, e, m in zip(joint_names, effort, motors, strict=True) if e > m.effort + 1e-9]
    if over:
        raise ValueError(f"URDF effort limit above the motor's peak torque for {', '.join(over)}")
    return ActuatorTable(
        joint_names=tuple(joint_names),
        motor=tuple(m.name for m in motors),
        armature=np.array([m.armature for m in motors]),
        kp=kp,
        kd=np.array([m.kd for m in motors]),
        effort_limit=effort,
        action_scale=ACTION_SCALE_FACTOR * effort / kp,
    )


ACTUATORS: ActuatorTable = build_actuator_table()
"""The G1 actuator table in JOINT_NAMES order."""
