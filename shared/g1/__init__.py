"""The shared Unitree G1 (29 DoF) model: constants, actuator table, Pinocchio and MuJoCo builders.

Importing this package needs numpy and the example-robot-data URDF only: Pinocchio is imported
by ``build_pinocchio_model``, MuJoCo by the MuJoCo builders, when first called.
Conventions: Pinocchio q = [xyz, quat x y z w, 29 joints]; MuJoCo qpos = [xyz, quat w x y z,
29 joints]; joint arrays are [29] in JOINT_NAMES order (see ``shared.g1.mujoco_model`` for the
MuJoCo model's layout and names).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from shared.g1.actuators import ACTUATORS, MOTORS, ActuatorTable, Motor, build_actuator_table, motor_for_joint
from shared.g1.description import (
    CAMERA_FOVY_DEG,
    CAMERA_POS,
    CAMERA_RESOLUTION,
    CAMERA_RPY,
    CONTROL_DT,
    DECIMATION,
    DEFAULT_BASE_HEIGHT,
    DEFAULT_JOINT_POS,
    DEFAULT_POSE,
    FOOT_BODIES,
    FOOT_SOLE_OFFSET,
    FOOT_SPHERE_CENTERS,
    FOOT_SPHERE_RADIUS,
    HAND_BODIES,
    HAND_LINKS,
    HAND_OFFSETS,
    IMU_POS,
    JOINT_INDEX,
    JOINT_LOWER,
    JOINT_NAMES,
    JOINT_UPPER,
    JOINT_VELOCITY_LIMIT,
    NUM_JOINTS,
    PELVIS_BODY,
    PELVIS_IMU_POS,
    SIM_DT,
    SOFT_JOINT_LOWER,
    SOFT_JOINT_UPPER,
    SOFT_LIMIT_FACTOR,
    TORSO_BODY,
    URDF_EFFORT_LIMIT,
    joint_array,
    scaled_joint_range,
    select_joints,
)
from shared.g1.names import (
    CAMERA,
    FLOOR_GEOM,
    FOOT_GEOMS,
    FOOT_SITES,
    FREE_JOINT,
    GROUND_GROUP,
    HAND_SITES,
    IMU_SITE,
    KEYFRAME,
    PELVIS_IMU_SITE,
    ROBOT_COLLISION_GROUP,
    TERRAIN_GEOM,
    VISUAL_GROUP,
)
from shared.g1.pinocchio_model import (
    FOOT_FRAMES,
    HAND_FRAMES,
    build_pinocchio_model,
    mujoco_qpos_to_pinocchio,
    pinocchio_q_to_mujoco,
)
from shared.g1.urdf import mesh_dir, urdf_path

if TYPE_CHECKING:
    import mujoco

    from shared.heightfield import Heightfield


def build_mujoco_spec(terrain: Heightfield | None = None, *, self_collision: bool = False,
                      body_collision: bool = True, visual: bool = False,
                      friction_cone: str = "elliptic") -> mujoco.MjSpec:
    """Fresh, uncompiled G1 MjSpec; see ``shared.g1.mujoco_model.build_mujoco_spec``."""
    from shared.g1 import mujoco_model

    return mujoco_model.build_mujoco_spec(terrain, self_collision=self_collision, body_collision=body_collision,
                                          visual=visual, friction_cone=friction_cone)


def build_mujoco_model(terrain: Heightfield | None = None, *, self_collision: bool = False,
                       body_collision: bool = True, visual: bool = False) -> mujoco.MjModel:
    """Compiled G1 MjModel; see ``shared.g1.mujoco_model.build_mujoco_model``."""
    from shared.g1 import mujoco_model

    return mujoco_model.build_mujoco_model(terrain, self_collision=self_collision,
                                           body_collision=body_collision, visual=visual)


__all__ = [
    "ACTUATORS", "MOTORS", "ActuatorTable", "Motor", "build_actuator_table", "motor_for_joint",
    "CAMERA_FOVY_DEG", "CAMERA_POS", "CAMERA_RESOLUTION", "CAMERA_RPY", "CONTROL_DT", "DECIMATION",
    "DEFAULT_BASE_HEIGHT", "DEFAULT_JOINT_POS", "DEFAULT_POSE", "FOOT_BODIES", "FOOT_SOLE_OFFSET",
    "FOOT_SPHERE_CENTERS", "FOOT_SPHERE_RADIUS", "HAND_BODIES", "HAND_LINKS", "HAND_OFFSETS", "IMU_POS",
    "JOINT_INDEX", "JOINT_LOWER", "JOINT_NAMES", "JOINT_UPPER", "JOINT_VELOCITY_LIMIT", "NUM_JOINTS",
    "PELVIS_BODY", "PELVIS_IMU_POS", "SIM_DT", "SOFT_JOINT_LOWER", "SOFT_JOINT_UPPER", "SOFT_LIMIT_FACTOR",
    "TORSO_BODY", "URDF_EFFORT_LIMIT", "joint_array", "scaled_joint_range", "select_joints",
    "CAMERA", "FLOOR_GEOM", "FOOT_GEOMS", "FOOT_SITES", "FREE_JOINT", "GROUND_GROUP", "HAND_SITES",
    "IMU_SITE", "KEYFRAME", "PELVIS_IMU_SITE", "ROBOT_COLLISION_GROUP", "TERRAIN_GEOM", "VISUAL_GROUP",
    "FOOT_FRAMES", "HAND_FRAMES", "build_pinocchio_model", "mujoco_qpos_to_pinocchio", "pinocchio_q_to_mujoco",
    "mesh_dir", "urdf_path", "build_mujoco_spec", "build_mujoco_model",
]
