"""Safety checks and limits of the runtime; a trip names its cause and drops the robot to damping.

Trips (latched, logged): LowState watchdog, tilt, joint outside its limits x ratio, NaN/Inf in the
state, observation or action, stale depth, e-stop. Limits (applied every command, counted):
command clamped to the envelope, target step per policy step (action rate), torque clipping done in
target space, kp/kd caps (a bundle above them is refused at load).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bundle import Bundle
from .manifest import BundleError

KP_CAP = 300.0
"""N*m/rad: no bundle may command a stiffer joint (the G1's own gains are <= 150)."""
KD_CAP = 10.0
"""N*m*s/rad: no bundle may command more damping per joint."""


@dataclass(frozen=True)
class SafetyConfig:
    """Bounds of the checks (bundle.yaml ``safety``)."""

    watchdog_s: float = 0.1
    """Damping when the newest LowState is older than this (s)."""
    max_tilt: float = 1.0
    """Damping when the base tilts more than this (rad) from upright (the training termination)."""
    joint_limit_ratio: float = 1.05
    """Damping when a joint leaves its [lower, upper] range scaled by this about the range's middle."""
    torque_ratio: float = 1.0
    """Targets are clipped so that the PD torque stays within this share of each joint's effort limit."""
    max_target_step: float = 0.6
    """Largest change (rad) of a joint target from one policy step to the next (action-rate limit)."""
    damping_kd: float = 8.0
    """kd of the damping command (kp 0)."""
    depth_timeout_s: float = 0.2
    """Damping when a depth policy's newest frame is older than this (s)."""

    @classmethod
    def from_doc(cls, doc: dict) -> SafetyConfig:
        """From bundle.yaml's ``safety`` mapping; unknown or non-positive fields raise BundleError."""
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(doc) - known)
        if unknown:
            raise BundleError(f"bundle.yaml: safety: unknown field(s) {unknown}")
        for k, v in doc.items():
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not v > 0:
                raise BundleError(f"bundle.yaml: safety.{k}: expected a number > 0, got {v!r}")
        cfg = cls(**{k: float(v) for k, v in doc.items()})
        if cfg.damping_kd > KD_CAP:
            raise BundleError(f"bundle.yaml: safety.damping_kd: {cfg.damping_kd} exceeds the cap {KD_CAP}")
        return cfg


def check_gains(bundle: Bundle) -> None:
    """Refuse a bundle whose kp/kd exceed the caps or are negative, naming the joint."""
    for name, kp, kd in zip(bundle.joint_names, bundle.kp, bundle.kd, strict=True):
        if not 0 <= kp <= KP_CAP:
            raise BundleError(f"bundle.yaml: joint {name!r}: kp {kp} outside [0, {KP_CAP}]")
        if not 0 <= kd <= KD_CAP:
            raise BundleError(f"bundle.yaml: joint {name!r}: kd {kd} outside [0, {KD_CAP}]")


class Safety:
    """The checks over one bundle's joints (arrays [J] in policy order)."""

    def __init__(self, bundle: Bundle, cfg: SafetyConfig):
        check_gains(bundle)
        self.cfg = cfg
        self.names = bundle.joint_names
        mid, half = (bundle.lower + bundle.upper) / 2, (bundle.upper - bundle.lower) / 2
        self.q_low, self.q_high = mid - cfg.joint_limit_ratio * half, mid + cfg.joint_limit_ratio * half
        self.kp, self.kd = np.minimum(bundle.kp, KP_CAP), np.minimum(bundle.kd, KD_CAP)
        self.effort = bundle.effort_limit * cfg.torque_ratio
        self.cmd_low, self.cmd_high = bundle.command_low, bundle.command_high
        self.counts = {"command_clamped": 0, "rate_limited": 0, "torque_clipped": 0}
        """Steps on which each limit changed something."""

    def check_state(self, quat: np.ndarray, gyro: np.ndarray, q: np.ndarray, dq: np.ndarray) -> str | None:
        """The cause of a trip in this measured state, or None."""
        for what, a in (("imu quaternion", quat), ("imu gyroscope", gyro), ("joint position", q),
                        ("joint velocity", dq)):
            if not np.isfinite(a).all():
                return f"non-finite {what} in LowState"
        norm = float(np.linalg.norm(quat))
        if norm < 0.5:
            return f"invalid imu quaternion (norm {norm:.3f})"
        w, x, y, _ = quat / norm
        cos_tilt = 1.0 - 2.0 * (x * x + y * y)  # -projected_gravity_z: the body z axis against world z
        tilt = float(np.arccos(np.clip(cos_tilt, -1.0, 1.0)))
        if tilt > self.cfg.max_tilt:
            return f"tilt {tilt:.3f} rad > {self.cfg.max_tilt} rad"
        out = (q < self.q_low) | (q > self.q_high)
        if out.any():
            j = int(np.flatnonzero(out)[0])
            return (f"joint {self.names[j]} at {q[j]:.3f} rad outside [{self.q_low[j]:.3f}, {self.q_high[j]:.3f}] "
                    f"(limits x {self.cfg.joint_limit_ratio})")
        return None

    @staticmethod
    def check_finite(what: str, a: np.ndarray) -> str | None:
        """Cause if ``a`` holds a NaN or Inf."""
        return None if np.isfinite(a).all() else f"non-finite {what}"

    def clamp_command(self, command: np.ndarray) -> np.ndarray:
        """The command clamped to the training envelope."""
        out = np.clip(command, self.cmd_low, self.cmd_high)
        self.counts["command_clamped"] += int(not np.array_equal(out, command))
        return out

    def limit_rate(self, target: np.ndarray, previous: np.ndarray) -> np.ndarray:
        """Targets within ``max_target_step`` of the previous policy step's."""
        s = self.cfg.max_target_step
        out = np.clip(target, previous - s, previous + s)
        self.counts["rate_limited"] += int(not np.array_equal(out, target))
        return out

    def clip_torque(self, target: np.ndarray, q: np.ndarray, dq: np.ndarray, kp: np.ndarray,
                    kd: np.ndarray) -> np.ndarray:
        """Targets whose PD torque kp (target - q) - kd dq stays within +-effort (joints with kp > 0)."""
        stiff = kp > 0
        safe_kp = np.where(stiff, kp, 1.0)
        low = q + (-self.effort + kd * dq) / safe_kp
        high = q + (self.effort + kd * dq) / safe_kp
        out = np.where(stiff, np.clip(target, low, high), target)
        self.counts["torque_clipped"] += int(not np.array_equal(out, target))
        return out
