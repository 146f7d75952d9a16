"""Per-clip quality figures of a retargeted clip, and the keep/drop verdict."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stages.motion_retarget.config import QualityConfig
from stages.motion_retarget.contacts import runs
from stages.motion_retarget.keypoints import KEYPOINTS, Ground


@dataclass
class ClipQuality:
    """Quality figures of one clip (one row of quality.parquet)."""

    residual_max: dict[str, float]
    """Keypoint -> largest position residual over the clip (m); NaN for keypoints without a task."""
    residual_mean: dict[str, float]
    """Keypoint -> mean position residual (m)."""
    unconverged_frames: int
    """Frames whose IK hit its iteration limit."""
    iterations_mean: float
    """Mean IK iterations per frame."""
    limit_violations: int
    """(frame, joint) pairs past a URDF limit: after smoothing, or held at it by the IK while asked for more."""
    limit_excess_max: float
    """Largest excess beyond a limit (rad): after smoothing, or the IK's unconstrained step past a held limit."""
    foot_skate_max: float
    """Largest horizontal drift of a sole centre from where its contact began (m)."""
    foot_skate_speed: float
    """Mean horizontal sole speed over contact frames (m/s)."""
    penetration_max: float
    """Deepest foot contact sphere below the terrain (m)."""
    ground_lift_max: float
    """Largest vertical lift applied to keep the feet above the terrain (m)."""
    contact_frac: tuple[float, float]
    """Share of frames in contact (left, right)."""
    limit_excess_joint: str = ""
    """The joint of ``limit_excess_max`` (empty when no limit was exceeded)."""
    reasons: list[str] = field(default_factory=list)
    """Why the clip is dropped; empty when kept."""

    @property
    def kept(self) -> bool:
        """No threshold exceeded."""
        return not self.reasons


def residuals(sites: np.ndarray, targets: np.ndarray, keys: list[str]) -> tuple[dict[str, float], dict[str, float]]:
    """Max and mean |site - target| per keypoint in ``keys`` (others NaN); sites/targets [T, K, 3]."""
    d = np.linalg.norm(sites - targets, axis=-1)
    mx = {k: float("nan") for k in KEYPOINTS}
    mn = dict(mx)
    for k in keys:
        i = KEYPOINTS.index(k)
        mx[k], mn[k] = float(d[:, i].max()), float(d[:, i].mean())
    return mx, mn


def foot_skate(sole_xy: np.ndarray, contacts: np.ndarray, fps: float) -> tuple[float, float]:
    """Largest drift from contact start (m) and mean speed in contact (m/s); sole_xy [T, 2, 2]."""
    worst, speeds = 0.0, []
    for i in range(2):
        for r0, r1 in runs(contacts[:, i]):
            seg = sole_xy[r0:r1, i]
            worst = max(worst, float(np.linalg.norm(seg - seg[0], axis=-1).max()))
            if r1 - r0 > 1:
                speeds.append(np.linalg.norm(np.diff(seg, axis=0), axis=-1) * fps)
    return worst, float(np.concatenate(speeds).mean()) if speeds else 0.0


def penetration(sphere_pos: np.ndarray, radius: float, ground: Ground) -> np.ndarray:
    """[T] deepest sphere bottom below the terrain (>= 0) for sphere centres [T, S, 3]."""
    g = ground.height_at(sphere_pos[..., 0], sphere_pos[..., 1])
    return np.maximum(0.0, g - (sphere_pos[..., 2] - radius)).max(axis=-1)


def verdict(q: ClipQuality, duration: float, frames: int, cfg: QualityConfig) -> list[str]:
    """Reasons to drop a clip under ``cfg`` (empty list: keep)."""
    out = []
    finite = {k: v for k, v in q.residual_max.items() if np.isfinite(v)}
    if finite:
        worst = max(finite, key=finite.get)
        if finite[worst] > cfg.max_residual_m:
            out.append(f"IK residual {finite[worst]:.3f} m at {worst} > {cfg.max_residual_m} m")
        means = [v for v in q.residual_mean.values() if np.isfinite(v)]
        if np.mean(means) > cfg.mean_residual_m:
            out.append(f"mean IK residual {np.mean(means):.3f} m > {cfg.mean_residual_m} m")
    if q.unconverged_frames > cfg.max_unconverged_frac * frames:
        out.append(f"IK did not converge on {q.unconverged_frames} of {frames} frames "
                   f"(> {cfg.max_unconverged_frac:.0%})")
    if q.limit_excess_max > cfg.max_limit_excess_rad:
        out.append(f"joint limits exceeded by {q.limit_excess_max:.3f} rad at {q.limit_excess_joint} "
                   f"> {cfg.max_limit_excess_rad} rad")
    if q.foot_skate_max > cfg.max_foot_skate_m:
        out.append(f"foot skate {q.foot_skate_max:.3f} m > {cfg.max_foot_skate_m} m")
    if q.penetration_max > cfg.max_penetration_m:
        out.append(f"ground penetration {q.penetration_max:.3f} m > {cfg.max_penetration_m} m")
    if q.ground_lift_max > cfg.max_ground_lift_m:
        out.append(f"feet had to be lifted {q.ground_lift_max:.3f} m out of the terrain > {cfg.max_ground_lift_m} m")
    if duration < cfg.min_duration_s:
        out.append(f"duration {duration:.2f} s < {cfg.min_duration_s} s")
    return out

