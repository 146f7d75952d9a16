"""The Unitree ``unitree_hg`` LowCmd/LowState DDS types (G1), wire-compatible with unitree_sdk2.

Type names, field order and widths follow unitree_sdk2's IDL (``unitree_hg/msg/dds_``): the robot
matches a reader and writer by type name and decodes the XCDR1 layout, so both must be identical.
Written here on ``cyclonedds`` 11.0.1 because the PyPI ``unitree-sdk2`` 1.0.1 wheel fails on import
and pins a cyclonedds without a wheel for our Python (FACTS §8b).
"""

# No `from __future__ import annotations`: cyclonedds resolves the field annotations at runtime.
from dataclasses import dataclass, field

import cyclonedds.idl as idl
import cyclonedds.idl.annotations as annotate
import cyclonedds.idl.types as types

NUM_MOTORS = 35
"""Motor slots in every hg message (the G1 uses 0..28)."""
TOPIC_LOWCMD = "rt/lowcmd"
TOPIC_LOWSTATE = "rt/lowstate"
TOPIC_DRY_RUN = "rt/deploy/lowcmd_dry_run"
"""Where LowCmd goes until ``--live``: no Unitree process subscribes to it."""


@dataclass
@annotate.final
@annotate.autoid("sequential")
class MotorCmd_(idl.IdlStruct, typename="unitree_hg.msg.dds_.MotorCmd_"):
    """One motor command: the driver applies tau + kp (q - q_meas) + kd (dq - dq_meas)."""

    mode: types.uint8 = 0
    q: types.float32 = 0.0
    dq: types.float32 = 0.0
    tau: types.float32 = 0.0
    kp: types.float32 = 0.0
    kd: types.float32 = 0.0
    reserve: types.uint32 = 0


@dataclass
@annotate.final
@annotate.autoid("sequential")
class LowCmd_(idl.IdlStruct, typename="unitree_hg.msg.dds_.LowCmd_"):
    """rt/lowcmd: ``crc`` is CRC32 (``crc.lowcmd_crc``) over every word before it."""

    mode_pr: types.uint8 = 0
    mode_machine: types.uint8 = 0
    motor_cmd: types.array[MotorCmd_, NUM_MOTORS] = field(default_factory=lambda: [MotorCmd_() for _ in range(NUM_MOTORS)])
    reserve: types.array[types.uint32, 4] = field(default_factory=lambda: [0, 0, 0, 0])
    crc: types.uint32 = 0


@dataclass
@annotate.final
@annotate.autoid("sequential")
class IMUState_(idl.IdlStruct, typename="unitree_hg.msg.dds_.IMUState_"):
    """Pelvis IMU: quaternion (w, x, y, z), gyroscope (rad/s, body frame), accelerometer, rpy."""

    quaternion: types.array[types.float32, 4] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])
    gyroscope: types.array[types.float32, 3] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    accelerometer: types.array[types.float32, 3] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy: types.array[types.float32, 3] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    temperature: types.int16 = 0


@dataclass
@annotate.final
@annotate.autoid("sequential")
class MotorState_(idl.IdlStruct, typename="unitree_hg.msg.dds_.MotorState_"):
    """One motor's measured state."""

    mode: types.uint8 = 0
    q: types.float32 = 0.0
    dq: types.float32 = 0.0
    ddq: types.float32 = 0.0
    tau_est: types.float32 = 0.0
    temperature: types.array[types.int16, 2] = field(default_factory=lambda: [0, 0])
    vol: types.float32 = 0.0
    sensor: types.array[types.uint32, 2] = field(default_factory=lambda: [0, 0])
    motorstate: types.uint32 = 0
    reserve: types.array[types.uint32, 4] = field(default_factory=lambda: [0, 0, 0, 0])


@dataclass
@annotate.final
@annotate.autoid("sequential")
class LowState_(idl.IdlStruct, typename="unitree_hg.msg.dds_.LowState_"):
    """rt/lowstate, 500 Hz from the robot; ``wireless_remote`` carries the remote's keys and sticks."""

    version: types.array[types.uint32, 2] = field(default_factory=lambda: [0, 0])
    mode_pr: types.uint8 = 0
    mode_machine: types.uint8 = 0
    tick: types.uint32 = 0
    imu_state: IMUState_ = field(default_factory=IMUState_)
    motor_state: types.array[MotorState_, NUM_MOTORS] = field(
        default_factory=lambda: [MotorState_() for _ in range(NUM_MOTORS)])
    wireless_remote: types.array[types.uint8, 40] = field(default_factory=lambda: [0] * 40)
    reserve: types.array[types.uint32, 4] = field(default_factory=lambda: [0, 0, 0, 0])
    crc: types.uint32 = 0


TOPIC_DEPTH = "rt/deploy/depth"
"""The sim bridge's raw depth frames (the robot reads its RealSense directly)."""


@dataclass
@annotate.final
@annotate.autoid("sequential")
class DepthFrame_(idl.IdlStruct, typename="parkourformer.deploy.DepthFrame_"):
    """Raw depth (m, distance to the image plane), row-major, top row first, in the training camera model."""

    tick: types.uint32 = 0
    width: types.uint16 = 0
    height: types.uint16 = 0
    depth: types.sequence[types.float32] = field(default_factory=list)
