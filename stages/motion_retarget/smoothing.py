"""Resampling to the policy rate and zero-phase low-pass smoothing."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import butter, filtfilt
from scipy.spatial.transform import Rotation, Slerp


def resample_times(duration: float, fps: float) -> np.ndarray:
    """[T'] sample times 0, 1/fps, ... up to ``duration`` (inclusive within 1e-9)."""
    n = int(np.floor(duration * fps + 1e-9)) + 1
    return np.arange(n) / fps


def resample_positions(x: np.ndarray, fps_in: float, t_out: np.ndarray) -> np.ndarray:
    """Cubic-spline resampling of [T, ...] samples at ``fps_in`` onto times ``t_out`` (NaN columns stay NaN)."""
    t_in = np.arange(x.shape[0]) / fps_in
    if x.shape[0] == len(t_out) and np.allclose(t_in, t_out):
        return x.copy()
    flat = x.reshape(x.shape[0], -1)
    out = np.full((len(t_out), flat.shape[1]), np.nan)
    ok = np.all(np.isfinite(flat), axis=0)
    if x.shape[0] >= 4:
        out[:, ok] = CubicSpline(t_in, flat[:, ok], axis=0)(t_out)
    else:  # too few samples for a cubic
        for c in np.flatnonzero(ok):
            out[:, c] = np.interp(t_out, t_in, flat[:, c])
    return out.reshape((len(t_out),) + x.shape[1:])


def resample_rotations(R: np.ndarray, fps_in: float, t_out: np.ndarray) -> np.ndarray:
    """Slerp resampling of rotations [T, 3, 3] at ``fps_in`` onto ``t_out``."""
    t_in = np.arange(R.shape[0]) / fps_in
    if R.shape[0] == len(t_out) and np.allclose(t_in, t_out):
        return R.copy()
    return Slerp(t_in, Rotation.from_matrix(R))(np.clip(t_out, t_in[0], t_in[-1])).as_matrix()


def lowpass(x: np.ndarray, fps: float, cutoff_hz: float, order: int = 2) -> np.ndarray:
    """Zero-phase Butterworth low-pass of [T, ...] along time; returns x unchanged if too short to filter."""
    if cutoff_hz <= 0 or cutoff_hz >= 0.5 * fps:
        return x.copy()
    b, a = butter(order, cutoff_hz / (0.5 * fps))
    pad = 3 * max(len(a), len(b))
    if x.shape[0] <= pad:
        return x.copy()
    return filtfilt(b, a, x, axis=0, padtype="odd", padlen=pad)


def lowpass_quaternions_xyzw(q: np.ndarray, fps: float, cutoff_hz: float) -> np.ndarray:
    """Low-pass a [T, 4] unit-quaternion track (sign-continuous first), renormalised."""
    q = q.copy()
    for t in range(1, len(q)):
        if np.dot(q[t], q[t - 1]) < 0:
            q[t] = -q[t]
    q = lowpass(q, fps, cutoff_hz)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)
