"""Ray-cast depth of the terrain heightfield from the torso camera, for all envs at once.

Only the cropped window's rays are cast (cropping first, then blurring, as the parkour config
does), all envs and pixels in one numba kernel (``raycast.cast_depth``) that intersects them
exactly with MuJoCo's triangulated heightfield. Depth is the distance to the image plane (along
the optical axis), in [near, far]; misses read as ``far``. Noise, blur, normalisation and latency
follow in a second kernel (``depth_image.process_depth``) fed with torch's random draws.
With ``kernels="warp"`` (the warp backend) both run as Warp kernels on the env's device instead
(``depth_device``): the same algorithm and draws, no host copy of poses or images.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from shared.sim.config import DepthConfig
from shared.sim.depth_image import process_depth
from shared.sim.heightmap import HeightMap
from shared.sim.numba_threads import numba_threads
from shared.sim.raycast import cast_depth, terrain_blocks


def camera_rays(cfg: DepthConfig, device: torch.device | str = "cpu") -> torch.Tensor:
    """[R, 3] ray directions of the kept pixels in the MuJoCo camera frame (x right, y up, -z forward).

    Each ray has z = -1, so its parameter is the depth along the optical axis. Row-major over
    the cropped window, top row first.
    """
    fx = (cfg.width / 2) / math.tan(math.radians(cfg.fov_x_deg) / 2)
    fy = (cfg.height / 2) / math.tan(math.radians(cfg.fov_y_deg) / 2)
    rows = torch.arange(cfg.crop_top, cfg.height - cfg.crop_bottom, device=device, dtype=torch.float32)
    cols = torch.arange(cfg.crop_left, cfg.width - cfg.crop_right, device=device, dtype=torch.float32)
    yn = (cfg.height / 2 - (rows + 0.5)) / fy
    xn = (cols + 0.5 - cfg.width / 2) / fx
    gy, gx = torch.meshgrid(yn, xn, indexing="ij")
    return torch.stack([gx.reshape(-1), gy.reshape(-1), -torch.ones(gx.numel(), device=device)], dim=-1)


class DepthCamera:
    """The torso depth camera of every env: rays, per-episode noise draws, processing and latency.

    ``render`` takes the camera poses (MuJoCo ``cam_xpos`` [N, 3], ``cam_xmat`` [N, 9]) and returns
    the processed image [N, 1, rows, cols] in [0, 1]; ``raw`` is the last clean depth (m), for tests.
    """

    def __init__(self, cfg: DepthConfig, hmap: HeightMap, num_envs: int, generator: torch.Generator,
                 device: torch.device | str = "cpu", threads: int = 0, kernels: str = "numba"):
        if kernels not in ("numba", "warp"):
            raise ValueError(f"depth kernels: expected 'numba' or 'warp', got {kernels!r}")
        self.cfg = cfg
        self.kernels = kernels
        """"numba" (host kernels) or "warp" (device kernels, ``depth_device``)."""
        self.threads = threads
        """numba threads of the kernels (0 = all cores)."""
        self.generator = generator
        self.rays = camera_rays(cfg, device)  # [R, 3]
        """[R, 3] kept-pixel ray directions in the camera frame."""
        self._rays = np.ascontiguousarray(self.rays.cpu().numpy(), dtype=np.float64)  # [R, 3] for the kernel
        field = hmap.field
        self._blocks = terrain_blocks(field.heights)
        self._grid = (float(field.origin[0]), float(field.origin[1]), float(field.resolution))
        rows, cols = cfg.out_shape
        self.shape = (rows, cols)
        n = num_envs
        self.jitter_pos = torch.zeros(n, 3, device=device)
        """[N, 3] per-episode camera position error (camera frame, m)."""
        self.jitter_rot = torch.eye(3, device=device).repeat(n, 1, 1)
        """[N, 3, 3] per-episode camera rotation error."""
        self.delayed = torch.zeros(n, dtype=torch.bool, device=device)
        """[N] bool: this episode sees the previous frame (0-1 frame latency)."""
        self.previous = torch.ones(n, 1, rows, cols, device=device)
        """[N, 1, rows, cols] the last processed frame."""
        self.raw = torch.full((n, 1, rows, cols), cfg.far, device=device)
        """[N, 1, rows, cols] the last clean ray-cast depth (m), before noise and processing."""
        nz = cfg.noise
        self.post = nz.level > 0 and (nz.latency_frames > 1 or nz.frozen_prob > 0 or nz.extra_blur_sigma > 0)
        """Whether the evaluation-strength models (multi-frame latency, frozen frames, extra blur) run
        after the kernel; off, the image is exactly the training pipeline's."""
        self.frames = torch.ones(n, nz.latency_frames, 1, rows, cols, device=device) if self.post else None
        """[N, K, 1, rows, cols] the last K undelayed images, oldest first (post path only)."""
        self.last_output = torch.ones(n, 1, rows, cols, device=device)
        """[N, 1, rows, cols] the image the policy saw last step (frozen frames repeat it)."""
        self.device_depth = None
        if kernels == "warp":
            from shared.sim.depth_device import DeviceDepth

            self.device_depth = DeviceDepth(self._blocks, self._grid, self._rays, cfg.near, cfg.far, device)
            return
        # compile (or load from numba's cache) now, so that the first step is not a JIT compile
        self._cast(np.zeros((1, 3)), np.eye(3)[None])
        one = np.ones((1, rows, cols), np.float32)
        process_depth(one, np.zeros((1, 2, rows, cols), np.float32), np.zeros_like(one), 0.1, 0.1, 0.1, 0.1,
                      float(cfg.near), float(cfg.far), True, np.zeros(1, np.bool_), one.copy(), np.empty_like(one))

    def reset(self, ids: torch.Tensor) -> None:
        """Draw the per-episode latency and pose jitter of envs ``ids``."""
        from shared.sim.rotations import matrix_from_euler_xyz

        nz, g, n = self.cfg.noise, self.generator, len(ids)
        if n == 0:
            return
        dev = self.rays.device
        if nz.latency:
            self.delayed[ids] = torch.rand(n, generator=g, device=dev) < nz.latency_prob * min(nz.level, 1.0)
        if nz.pose_jitter:
            p, r = nz.pose_jitter_pos * nz.level, nz.pose_jitter_rot * nz.level
            self.jitter_pos[ids] = (torch.rand(n, 3, generator=g, device=dev) * 2 - 1) * p
            self.jitter_rot[ids] = matrix_from_euler_xyz((torch.rand(n, 3, generator=g, device=dev) * 2 - 1) * r)

    def _cast(self, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """Depth [N, R] float32 (m) of the kept rays from camera positions [N, 3] and rotations [N, 3, 3]."""
        out = np.empty((len(pos), len(self._rays)), np.float32)
        with numba_threads(self.threads):
            cast_depth(*self._blocks[:3], *self._blocks.shape, *self._grid, np.ascontiguousarray(pos, dtype=np.float64),
                       np.ascontiguousarray(rot, dtype=np.float64), self._rays, float(self.cfg.near),
                       float(self.cfg.far), out)
        return out

    def cast(self, cam_pos: torch.Tensor, cam_mat: torch.Tensor, jitter: bool = True) -> torch.Tensor:
        """Clean depth [N, rows, cols] (m) from camera poses; with ``jitter`` the per-episode pose errors."""
        rot = cam_mat.reshape(-1, 3, 3).double()
        pos = cam_pos.double()
        if jitter and self.cfg.noise.pose_jitter:
            pos = pos + torch.einsum("nij,nj->ni", rot, self.jitter_pos.double())
            rot = rot @ self.jitter_rot.double()
        if self.device_depth is not None:
            return self.device_depth.cast(pos, rot).view(-1, *self.shape)
        d = torch.from_numpy(self._cast(pos.cpu().numpy(), rot.cpu().numpy()))
        return d.to(self.rays.device).view(-1, *self.shape)

    def render(self, cam_pos: torch.Tensor, cam_mat: torch.Tensor, fresh: torch.Tensor | None = None) -> torch.Tensor:
        """Processed depth [N, 1, rows, cols] in [0, 1]; envs in ``fresh`` (just reset) skip the latency."""
        cfg, nz, g = self.cfg, self.cfg.noise, self.generator
        raw = self.cast(cam_pos, cam_mat)[:, None]
        self.raw = raw
        n, (rows, cols) = len(raw), self.shape
        level = nz.level
        if nz.range_noise > 0 and level > 0:  # stereo: the error grows with the square of the range
            raw = raw + nz.range_noise * level * raw.square() * torch.randn(raw.shape, generator=g, device=raw.device)
        edge_p = min(nz.edge_prob * level, 1.0) if nz.edge_artifacts else 0.0
        drop_p = min(nz.dropout_prob * level, 1.0) if nz.dropout else 0.0
        std = nz.gaussian_std * level if nz.gaussian else 0.0
        # draws only for the models that are on (the kernel reads nothing else)
        uniform = (torch.rand(n, 2, rows, cols, generator=g, device=raw.device) if edge_p > 0 or drop_p > 0
                   else torch.zeros(0, 2, 0, 0))
        normal = torch.randn(n, rows, cols, generator=g, device=raw.device) if std > 0 else torch.zeros(0, 0, 0)
        delayed = self.delayed if fresh is None else self.delayed & ~fresh  # all False without latency
        # the post path does the latency itself (K frames), so the kernel's 1-frame latency is off there
        kernel_delayed = torch.zeros_like(delayed) if self.post else delayed
        if self.device_depth is not None:
            image = self.device_depth.process(raw[:, 0], uniform, normal, edge_p, nz.edge_threshold, drop_p, std,
                                              cfg.blur, kernel_delayed, self.previous.view(n, rows, cols))[:, None]
            if self.post:
                image = self._post_process(image, delayed, fresh)
            self.last_output = image
            return image
        previous = self.previous.cpu()
        out = np.empty((n, rows, cols), np.float32)
        with numba_threads(self.threads):
            process_depth(raw.cpu().numpy()[:, 0], uniform.cpu().numpy(), normal.cpu().numpy(), float(edge_p),
                          float(nz.edge_threshold), float(drop_p), float(std), float(cfg.near), float(cfg.far),
                          bool(cfg.blur), kernel_delayed.cpu().numpy(), previous.numpy()[:, 0], out)
        self.previous = previous.to(raw.device)
        image = torch.from_numpy(out).to(raw.device)[:, None]  # [N, 1, rows, cols]
        if self.post:
            image = self._post_process(image, delayed, fresh)
        self.last_output = image
        return image

    def _post_process(self, image: torch.Tensor, delayed: torch.Tensor, fresh: torch.Tensor | None) -> torch.Tensor:
        """Extra blur, K-frame latency and frozen frames of processed images [N, 1, rows, cols]."""
        nz, g, n = self.cfg.noise, self.generator, len(image)
        if nz.extra_blur_sigma > 0:
            image = gaussian_blur(image, nz.extra_blur_sigma * nz.level)
        new = torch.zeros(n, dtype=torch.bool, device=image.device) if fresh is None else fresh
        self.frames[new] = image[new, None].expand(-1, self.frames.shape[1], -1, -1, -1)
        out = torch.where(delayed[:, None, None, None], self.frames[:, 0], image)
        self.frames = torch.cat([self.frames[:, 1:], image[:, None]], dim=1)
        if nz.frozen_prob > 0:
            frozen = (torch.rand(n, generator=g, device=image.device) < min(nz.frozen_prob * nz.level, 1.0)) & ~new
            out = torch.where(frozen[:, None, None, None], self.last_output, out)
        return out


def gaussian_blur(image: torch.Tensor, sigma: float) -> torch.Tensor:
    """Separable Gaussian blur of [N, 1, H, W] (radius ceil(2 sigma), edges replicated)."""
    r = max(1, math.ceil(2 * sigma))
    x = torch.arange(-r, r + 1, dtype=image.dtype, device=image.device)
    taps = torch.exp(-x.square() / (2 * sigma**2))
    taps = taps / taps.sum()
    padded = torch.nn.functional.pad(image, (r, r, r, r), mode="replicate")
    out = torch.nn.functional.conv2d(padded, taps.view(1, 1, 1, -1))
    return torch.nn.functional.conv2d(out, taps.view(1, 1, -1, 1))
