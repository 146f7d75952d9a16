"""Depth frames on the robot: the training processing (FACTS §3) in numpy, and the frame sources.

``DepthProcessor`` turns a raw depth image (m, distance to the image plane, at the training camera
model's resolution and intrinsics) into the policy's [1, rows, cols] image exactly as
shared/sim/depth_image.py does with its noise models off: holes (<= 0 or not finite, what a
RealSense reports for no return) read as far, as training's dropout model makes them; crop; clamp to
[near, far]; separable 3x3 Gaussian blur with edges replicated; (d - near) / (far - near).

Sources: ``RealSenseSource`` (pyrealsense2, the D435 on the torso), reprojected by pinhole into the
training intrinsics; ``DdsDepthSource`` (the sim bridge's frames). Without a camera the runtime
refuses to start a depth policy (``NoCamera``).
"""

from __future__ import annotations

import math
import time
from typing import Protocol

import numpy as np

from .bundle import DepthSpec


class NoCamera(RuntimeError):
    """No depth camera is available for a policy that needs one."""


def blur_taps(sigma: float) -> tuple[float, float, float]:
    """Normalised 1D taps of the 3-tap Gaussian (the 3x3 kernel is their outer product)."""
    side = math.exp(-1.0 / (2 * sigma**2))
    return (side / (1 + 2 * side), 1 / (1 + 2 * side), side / (1 + 2 * side))


class DepthProcessor:
    """Raw [height, width] metres -> [1, rows, cols] float32 in [0, 1]."""

    def __init__(self, spec: DepthSpec):
        self.spec = spec
        self.taps = np.array(blur_taps(spec.blur_sigma), np.float32)

    def __call__(self, raw: np.ndarray) -> np.ndarray:
        s = self.spec
        if raw.shape != (s.height, s.width):
            raise ValueError(f"depth frame: expected shape {(s.height, s.width)}, got {raw.shape}")
        d = raw[s.crop_top:s.height - s.crop_bottom, s.crop_left:s.width - s.crop_right].astype(np.float32)
        d = np.where(np.isfinite(d) & (d > 0), d, np.float32(s.far))
        d = np.clip(d, s.near, s.far).astype(np.float32)
        if s.blur:
            wl, wc, wr = self.taps
            p = np.pad(d, ((0, 0), (1, 1)), mode="edge")
            d = wl * p[:, :-2] + wc * p[:, 1:-1] + wr * p[:, 2:]
            p = np.pad(d, ((1, 1), (0, 0)), mode="edge")
            d = wl * p[:-2] + wc * p[1:-1] + wr * p[2:]
        out = np.clip((d - s.near) / (s.far - s.near), 0.0, 1.0)
        return out.astype(np.float32)[None]


def pixel_rays(spec: DepthSpec) -> tuple[np.ndarray, np.ndarray]:
    """(xn [width], yn [height]) normalised image coordinates of the training camera's pixel centres (x right, y up)."""
    fx = (spec.width / 2) / math.tan(math.radians(spec.fov_x_deg) / 2)
    fy = (spec.height / 2) / math.tan(math.radians(spec.fov_y_deg) / 2)
    xn = (np.arange(spec.width) + 0.5 - spec.width / 2) / fx
    yn = (spec.height / 2 - (np.arange(spec.height) + 0.5)) / fy
    return xn, yn


def reproject(native: np.ndarray, fx: float, fy: float, cx: float, cy: float, spec: DepthSpec) -> np.ndarray:
    """Nearest-pixel resample of a native depth image (m; pinhole fx, fy, cx, cy; y down) into the training camera."""
    xn, yn = pixel_rays(spec)
    u = np.rint(fx * xn + cx - 0.5).astype(int)
    v = np.rint(-fy * yn + cy - 0.5).astype(int)
    h, w = native.shape
    inside_u, inside_v = (u >= 0) & (u < w), (v >= 0) & (v < h)
    out = native[np.clip(v, 0, h - 1)][:, np.clip(u, 0, w - 1)].astype(np.float32)
    out[~inside_v] = 0.0  # outside the native view: a hole (reads as far)
    out[:, ~inside_u] = 0.0
    return out


class DepthSource(Protocol):
    """Where raw frames come from."""

    def latest(self) -> tuple[np.ndarray, float] | None:
        """(raw [height, width] metres in the training camera model, capture time) or None if no new frame."""


class RealSenseSource:
    """A RealSense D435 through pyrealsense2: z16 depth, reprojected into the training intrinsics."""

    def __init__(self, spec: DepthSpec, width: int = 424, height: int = 240, fps: int = 90):
        try:
            import pyrealsense2 as rs  # the [realsense] extra
        except ImportError as exc:
            raise NoCamera(f"pyrealsense2 is not installed ({exc}); pip install '.[realsense]'") from None
        ctx = rs.context()
        if len(ctx.query_devices()) == 0:
            raise NoCamera("no RealSense device found")
        self.rs, self.spec = rs, spec
        self.pipe = rs.pipeline()
        cfg = rs.config()
        cfg.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        profile = self.pipe.start(cfg)
        self.scale = profile.get_device().first_depth_sensor().get_depth_scale()
        intr = profile.get_stream(rs.stream.depth).as_video_stream_profile().get_intrinsics()
        self.intrinsics = (intr.fx, intr.fy, intr.ppx, intr.ppy)

    def latest(self) -> tuple[np.ndarray, float] | None:
        frames = self.pipe.poll_for_frames()
        if not frames:
            return None
        depth = frames.get_depth_frame()
        native = np.asanyarray(depth.get_data()).astype(np.float32) * self.scale
        return reproject(native, *self.intrinsics, self.spec), time.monotonic()


class DdsDepthSource:
    """Frames published by the sim bridge on ``messages.TOPIC_DEPTH``."""

    def __init__(self, reader, spec: DepthSpec):
        self.reader, self.spec = reader, spec

    def latest(self) -> tuple[np.ndarray, float] | None:
        msg = self.reader.take_latest()
        if msg is None:
            return None
        raw = np.asarray(msg.depth, np.float32).reshape(self.spec.height, self.spec.width)
        return raw, time.monotonic()
