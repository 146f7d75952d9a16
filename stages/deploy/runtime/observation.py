"""The policy observation o_t rebuilt from LowState, term by term as the training env built it.

Terms (names as in shared/policy_obs.py; order, widths and scales come from the bundle):
base_ang_vel = IMU gyroscope (pelvis, body frame), projected_gravity = R(quat)^T (0, 0, -1),
velocity_command, joint_pos - default_pos, joint_vel, last_action, each multiplied by its scale;
with a gait clock (``observation.gait_clock``), gait_phase = (sin 2 pi phi, cos 2 pi phi) with
phi = control steps since the policy started x dt / period, mod 1 (the env's episode clock).
Joint terms are in policy order (gathered from the motor slots by name). The history holds the
last ``frames`` frames, oldest first, and is filled with the first frame when the policy starts
(as the env fills it at reset).
"""

from __future__ import annotations

import numpy as np

from .bundle import Bundle
from .manifest import BundleError

KNOWN_TERMS = ("base_ang_vel", "projected_gravity", "velocity_command", "joint_pos", "joint_vel", "last_action",
               "gait_phase")


def projected_gravity(quat_wxyz: np.ndarray) -> np.ndarray:
    """[3] unit gravity in the base frame for a (w, x, y, z) quaternion (R^T v, as shared/sim/rotations.py)."""
    w, u = quat_wxyz[0], quat_wxyz[1:]
    v = np.array([0.0, 0.0, -1.0])
    t = 2.0 * np.cross(u, v)
    return v - w * t + np.cross(u, t)


class ObservationBuilder:
    """o_t [D] and the history [frames, D] from measured state, in the bundle's layout."""

    def __init__(self, bundle: Bundle):
        for name, width, _ in bundle.obs_terms:
            if name not in KNOWN_TERMS:
                raise BundleError(f"bundle.yaml: observation.terms: unknown term {name!r} (runtime knows {KNOWN_TERMS})")
            want = 3 if name in KNOWN_TERMS[:3] else 2 if name == "gait_phase" else len(bundle.joint_names)
            if name == "gait_phase" and bundle.gait_period is None:
                raise BundleError("bundle.yaml: observation.terms: gait_phase needs observation.gait_clock.period_s")
            if width != want:
                raise BundleError(f"bundle.yaml: observation.terms: {name} has width {width}, expected {want}")
        self.terms = bundle.obs_terms
        self.sdk_index = bundle.sdk_index
        self.default_pos = bundle.default_pos
        self.dim = bundle.obs_dim
        self.frames = bundle.history
        self.history = np.zeros((self.frames, self.dim), np.float32)
        """[frames, D] oldest first."""
        self.started = False
        self.gait_period = bundle.gait_period
        self.control_dt = bundle.control_dt
        self.steps = 0
        """Frames built since the policy started (the gait clock's time in control steps)."""

    def gait_phase(self) -> np.ndarray:
        """[2] (sin, cos) of the gait cycle phase of the next frame."""
        phi = (self.steps * self.control_dt / self.gait_period) % 1.0 if self.gait_period else 0.0
        return np.array([np.sin(2 * np.pi * phi), np.cos(2 * np.pi * phi)])

    def joints(self, motor_q: np.ndarray, motor_dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q [J], dq [J]) in policy order from the motor-slot arrays [35]."""
        return motor_q[self.sdk_index], motor_dq[self.sdk_index]

    def frame(self, quat: np.ndarray, gyro: np.ndarray, q: np.ndarray, dq: np.ndarray, command: np.ndarray,
              last_action: np.ndarray) -> np.ndarray:
        """o_t [D] float32; joint arrays [J] in policy order."""
        parts = {"base_ang_vel": gyro, "projected_gravity": projected_gravity(quat), "velocity_command": command,
                 "joint_pos": q - self.default_pos, "joint_vel": dq, "last_action": last_action,
                 "gait_phase": self.gait_phase()}
        self.steps += 1
        return np.concatenate([parts[name] * scale for name, _, scale in self.terms]).astype(np.float32)

    def push(self, frame: np.ndarray) -> np.ndarray:
        """Append o_t (the first one fills every slot); the history [frames, D]."""
        if not self.started:
            self.history[:] = frame
            self.started = True
        else:
            self.history[:-1] = self.history[1:]
            self.history[-1] = frame
        return self.history

    def reset(self) -> None:
        """The next push fills the history again and the gait clock starts over."""
        self.started = False
        self.steps = 0
