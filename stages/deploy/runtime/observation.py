"""The policy observation o_t rebuilt from LowState, term by term as the training env built it.

Terms (names as in shared/policy_obs.py; order, widths and scales come from the bundle):
base_ang_vel = IMU gyroscope (pelvis, body frame), projected_gravity = R(quat)^T (0, 0, -1),
velocity_command, joint_pos - default_pos, joint_vel, last_action, each multiplied by its scale.
Joint terms are in policy order (gathered from the motor slots by name). The history holds the
last ``frames`` frames, oldest first, and is filled with the first frame when the policy starts
(as the env fills it at reset).
"""

from __future__ import annotations

import numpy as np

from .bundle import Bundle
from .manifest import BundleError

KNOWN_TERMS = ("base_ang_vel", "projected_gravity", "velocity_command", "joint_pos", "joint_vel", "last_action")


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
            want = 3 if name in KNOWN_TERMS[:3] else len(bundle.joint_names)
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

    def joints(self, motor_q: np.ndarray, motor_dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q [J], dq [J]) in policy order from the motor-slot arrays [35]."""
        return motor_q[self.sdk_index], motor_dq[self.sdk_index]

    def frame(self, quat: np.ndarray, gyro: np.ndarray, q: np.ndarray, dq: np.ndarray, command: np.ndarray,
              last_action: np.ndarray) -> np.ndarray:
        """o_t [D] float32; joint arrays [J] in policy order."""
        parts = {"base_ang_vel": gyro, "projected_gravity": projected_gravity(quat), "velocity_command": command,
                 "joint_pos": q - self.default_pos, "joint_vel": dq, "last_action": last_action}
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
        """The next push fills the history again."""
        self.started = False
