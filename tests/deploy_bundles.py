"""Bundles of the test policies (tests/deploy_policies.py) written by the deploy stage's writer, no gate."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from deploy_policies import export_policy

from shared.config import build
from stages.deploy.bundle_writer import write_bundle
from stages.deploy.config import DeployConfig
from stages.deploy.runtime.manifest import write_manifest
from stages.deploy.runtime.messages import NUM_MOTORS, IMUState_, LowState_, MotorState_
from stages.deploy.runtime.remote import encode_remote


def make_bundle(root: Path, kind: str = "stand", depth: bool = False, order: list[str] | None = None,
                params: dict | None = None, gait_clock: bool = False, gait_reference=None,
                stand_amplitude: float | None = None) -> Path:
    """Export a test policy and write its bundle (with manifest) under ``root``; the bundle folder."""
    policy = export_policy(root / "src" / "policy.onnx", kind=kind, depth=depth, order=order,
                           gait_clock=gait_clock or gait_reference is not None, gait_reference=gait_reference,
                           stand_amplitude=stand_amplitude)
    out = root / "bundle"
    out.mkdir(parents=True)
    write_bundle(out, policy, None, build(DeployConfig, params or {}, "deploy"), {"git_commit": "test"})
    write_manifest(out)
    return out


def lowstate(q: np.ndarray, dq: np.ndarray | None = None, quat=(1.0, 0.0, 0.0, 0.0), gyro=(0.0, 0.0, 0.0),
             keys: tuple[str, ...] = (), sticks=(0.0, 0.0, 0.0, 0.0), mode_machine: int = 5) -> LowState_:
    """A LowState with motor slots 0..len(q)-1 at ``q`` / ``dq`` (SDK order)."""
    dq = np.zeros_like(q) if dq is None else dq
    motors = [MotorState_(q=float(q[i]), dq=float(dq[i])) for i in range(len(q))]
    motors += [MotorState_() for _ in range(NUM_MOTORS - len(q))]
    lx, rx, ry, ly = sticks
    return LowState_(mode_machine=mode_machine, imu_state=IMUState_(quaternion=list(quat), gyroscope=list(gyro)),
                     motor_state=motors, wireless_remote=encode_remote(keys, lx=lx, rx=rx, ry=ry, ly=ly))
