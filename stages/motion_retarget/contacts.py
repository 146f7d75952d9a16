"""Foot contacts, and putting the G1's feet on the ground with stance feet pinned.

Detection runs on the human keypoints (before scaling), where the terrain and the
foot's rest heights are known: a foot is in contact while both its ankle and toe
keypoints are within ``height`` of their flat-foot height above the terrain and
both move slower than ``speed``. Runs shorter than ``min_duration`` are dropped and
gaps shorter than it are filled.

Grounding runs on the scaled keypoints (``ground_feet``):

1. each contact run of a foot gets one foothold: the run's mean ankle xy and yaw,
   at the terrain height under the G1 footprint plus the G1 ankle's sole height;
2. the whole body is shifted vertically by the smallest gap between a stance ankle
   and its foothold (interpolated through flight, smoothed), so every stance leg
   can reach (the other one bends a little more);
3. each ankle (and toe; half of it at the knee) is moved by its remaining offset to
   the foothold: exactly in stance, blended linearly across each swing, so the
   stance foot is still and the swing foot joins it without a jump;
4. foot orientation targets are flat (pitch 0, the run's yaw) in stance;
5. swing feet are kept above the terrain (flat-foot footprint), so nothing is
   ever placed below the ground.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import binary_closing, binary_opening, gaussian_filter1d

from stages.motion_retarget.frames import foot_yaw_elevation, yaw_pitch_matrix
from stages.motion_retarget.keypoints import KP, SIDES, Ground


@dataclass(frozen=True)
class FootGeometry:
    """The G1 footprint around the ankle keypoint, and keypoint heights above the sole when flat."""

    back: float
    """Footprint behind the ankle keypoint (m)."""
    front: float
    """Footprint ahead of the ankle keypoint (m)."""
    half_width: float
    """Half the footprint width (m)."""
    ankle_height: float
    """Ankle keypoint above the sole (m)."""
    toe_height: float
    """Toe keypoint above the sole (m)."""
    toe_forward: float
    """Toe keypoint ahead of the ankle keypoint along the flat foot (m)."""


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the True runs of a 1-D bool array."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def estimate_ground(positions: np.ndarray) -> Ground:
    """Flat ground for sources without terrain: the 2nd percentile of the lowest foot keypoint."""
    feet = positions[:, [KP["left_ankle"], KP["right_ankle"], KP["left_toe"], KP["right_toe"]], 2]
    return Ground(base=float(np.percentile(feet.min(axis=1), 2)))


def estimate_rest_heights(positions: np.ndarray, ground: Ground) -> dict[str, float]:
    """Flat-foot heights of the ankle and toe keypoints: their 5th-percentile height above the terrain."""
    out = {}
    for part in ("ankle", "toe"):
        h = [positions[:, KP[f"{s}_{part}"], 2] - ground.height_at(positions[:, KP[f"{s}_{part}"], 0],
                                                                   positions[:, KP[f"{s}_{part}"], 1])
             for s in SIDES]
        out[part] = float(np.percentile(np.concatenate(h), 5))
    return out


def detect_contacts(positions: np.ndarray, fps: float, ground: Ground, rest: dict[str, float], height: float,
                    speed: float, min_duration: float) -> np.ndarray:
    """[T, 2] bool contact flags (left, right) from human keypoints [T, K, 3]."""
    T = positions.shape[0]
    out = np.zeros((T, 2), dtype=bool)
    n = max(1, int(round(min_duration * fps)))
    for i, s in enumerate(SIDES):
        ok = np.ones(T, dtype=bool)
        for part in ("ankle", "toe"):
            p = positions[:, KP[f"{s}_{part}"]]
            h = p[:, 2] - ground.height_at(p[:, 0], p[:, 1]) - rest[part]
            v = np.linalg.norm(np.gradient(p, axis=0), axis=-1) * fps if T > 1 else np.zeros(T)
            ok &= (h < height) & (v < speed)
        if n > 1:
            ok = binary_closing(np.pad(ok, n), structure=np.ones(n))[n:-n]
            ok = binary_opening(np.pad(ok, n, mode="edge"), structure=np.ones(n))[n:-n]
        out[:, i] = ok
    return out


def _interp_through(values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Fill [T, D] rows where ``known`` is False by linear interpolation in time (edges held)."""
    if not known.any():
        return np.zeros_like(values)
    idx = np.arange(len(values))
    out = values.copy()
    for d in range(values.shape[1]):
        out[:, d] = np.interp(idx, idx[known], values[known, d])
    return out


@dataclass
class Grounded:
    """Scaled keypoints with the feet on the ground."""

    positions: np.ndarray
    """[T, K, 3] keypoint targets."""
    foot_rotations: np.ndarray
    """[T, 2, 3, 3] foot orientation targets (left, right)."""
    body_shift: np.ndarray
    """[T] vertical shift applied to the whole body (m)."""


def ground_feet(positions: np.ndarray, contacts: np.ndarray, ground: Ground, fps: float, foot: FootGeometry,
                rest_elevation: np.ndarray) -> Grounded:
    """Steps 1-5 of the module docstring on scaled keypoints [T, K, 3]; ``rest_elevation`` [2] per foot."""
    p = positions.copy()
    T = p.shape[0]
    yaw = np.zeros((T, 2))
    pitch = np.zeros((T, 2))
    hold = np.full((T, 2, 4), np.nan)  # per frame in contact: foothold x, y, z, yaw
    for i, s in enumerate(SIDES):
        fy, el = foot_yaw_elevation(p, s)
        yaw[:, i] = np.unwrap(fy)
        pitch[:, i] = -(el - rest_elevation[i])
        a = p[:, KP[f"{s}_ankle"]]
        for r0, r1 in runs(contacts[:, i]):
            x, y = a[r0:r1, 0].mean(), a[r0:r1, 1].mean()
            h = float(np.angle(np.exp(1j * yaw[r0:r1, i]).mean()))
            z = float(ground.max_under(np.array([x]), np.array([y]), np.array([h]), foot.back, foot.front,
                                       foot.half_width)[0]) + foot.ankle_height
            hold[r0:r1, i] = (x, y, z, h)
    # 2. whole-body vertical shift
    gap = hold[:, :, 2] - p[:, [KP["left_ankle"], KP["right_ankle"]], 2]
    known = contacts.any(axis=1)
    # The lowest requirement wins, so no stance leg is ever stretched beyond the human's reach.
    need = np.where(contacts, gap, np.inf).min(axis=1)
    shift = _interp_through(np.where(known, need, 0.0)[:, None], known)[:, 0]
    shift = gaussian_filter1d(shift, 0.08 * fps, mode="nearest") if T > 3 else shift
    p[..., 2] += shift[:, None]
    # 3. per-foot offsets to the footholds, blended across swings
    rot = np.zeros((T, 2, 3, 3))
    for i, s in enumerate(SIDES):
        ia, it, ik = KP[f"{s}_ankle"], KP[f"{s}_toe"], KP[f"{s}_knee"]
        c = contacts[:, i]
        delta = np.where(c[:, None], hold[:, i, :3] - p[:, ia], 0.0)
        delta = _interp_through(delta, c)
        dyaw = _interp_through(np.where(c, np.angle(np.exp(1j * (hold[:, i, 3] - yaw[:, i]))), 0.0)[:, None], c)[:, 0]
        p[:, ia] += delta
        p[:, it] += delta
        p[:, ik] += 0.5 * delta
        fyaw = yaw[:, i] + dyaw
        # 4. flat in stance (keep the toe on the pinned foot's heading)
        fpitch = np.where(c, 0.0, pitch[:, i])
        if T > 3:
            fpitch = gaussian_filter1d(fpitch, 0.03 * fps, mode="nearest")
            fpitch[c] = 0.0
        rot[:, i] = yaw_pitch_matrix(fyaw, fpitch)
        p[c, it] = p[c, ia] + np.einsum("tij,tj->ti", rot[c, i], _flat_toe(int(c.sum()), foot))
        # 5. never below the terrain (flat-foot footprint at the target heading)
        floor = ground.max_under(p[:, ia, 0], p[:, ia, 1], fyaw, foot.back, foot.front, foot.half_width)
        lift = np.maximum(0.0, floor + foot.ankle_height - p[:, ia, 2])
        p[:, ia, 2] += lift
        p[:, it, 2] += lift
        toe_floor = ground.height_at(p[:, it, 0], p[:, it, 1]) + foot.toe_height
        p[:, it, 2] = np.maximum(p[:, it, 2], toe_floor)
    return Grounded(positions=p, foot_rotations=rot, body_shift=shift)


def _flat_toe(n: int, foot: FootGeometry) -> np.ndarray:
    """[n, 3] toe keypoint offset from the ankle keypoint in the frame of a flat G1 foot."""
    return np.tile([foot.toe_forward, 0.0, foot.toe_height - foot.ankle_height], (n, 1))
