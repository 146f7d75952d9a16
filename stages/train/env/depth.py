"""Ray-cast depth of the terrain heightfield from the torso camera, for all envs at once.

One batched ray march over every env and every kept pixel (FACTS §3): only the cropped
window's rays are cast (cropping first, then blurring, as the parkour config does).
Per ray, the search interval in depth comes from conservative terrain height bounds
around the camera; ``coarse_samples`` samples bracket the first crossing of the ray below
the surface and a few regula-falsi (Illinois) iterations locate it. Depth is the distance
to the image plane (along the optical axis), in [near, far], misses read as ``far``.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from stages.train.env.config import DepthConfig
from stages.train.env.heightmap import HeightMap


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


def march(hmap: HeightMap, origin: torch.Tensor, dirs: torch.Tensor, near: float, far: float,
          coarse_samples: int = 12, refine_iters: int = 5, reach: float | None = None,
          chunk: int = 64) -> torch.Tensor:
    """Depth [N, R] of rays origin [N, 3] + s * dirs [N, R, 3] against the heightfield, in [near, far].

    s is the ray parameter (the depth, when dirs have unit optical-axis component); ``reach``
    bounds the horizontal distance a ray travels up to ``far`` (default: far x max |dir|).
    Envs are processed ``chunk`` at a time so that the [chunk, R, K] temporaries stay in cache.
    """
    if reach is None:
        reach = far * float(torch.linalg.vector_norm(dirs.reshape(-1, 3), dim=-1).max())
    if len(origin) <= chunk:
        return _march(hmap, origin, dirs, near, far, coarse_samples, refine_iters, reach)
    return torch.cat([_march(hmap, origin[i:i + chunk], dirs[i:i + chunk], near, far, coarse_samples,
                             refine_iters, reach) for i in range(0, len(origin), chunk)])


def _march(hmap: HeightMap, origin: torch.Tensor, dirs: torch.Tensor, near: float, far: float,
           k: int, refine_iters: int, reach: float) -> torch.Tensor:
    oz = origin[:, 2:3]  # [N, 1]
    dz = dirs[..., 2]  # [N, R]
    hmin, hmax = hmap.bounds(origin[:, :2], reach)  # [N]
    down = dz < -1e-6
    inv = 1.0 / torch.where(down, -dz, torch.ones_like(dz))
    hmin, hmax = hmin - 1e-3, hmax + 1e-3  # a flat patch still brackets its own surface
    s_lo = torch.where(down, (oz - hmax[:, None]) * inv, torch.full_like(dz, near)).clamp(min=near)
    s_hi = torch.where(down, (oz - hmin[:, None]) * inv, torch.full_like(dz, far)).clamp(max=far)
    valid = s_lo < s_hi  # otherwise the ray's [near, far] segment stays above the terrain

    # coarse bracket: K samples per ray on the bilinear surface, one grid_sample for all
    frac = torch.linspace(0.0, 1.0, k, device=dirs.device)
    s = torch.addcmul(s_lo[..., None], (s_hi - s_lo)[..., None], frac)  # [N, R, K]
    o_uv = hmap.to_uv(origin[:, :2])[:, None, None, :]  # [N, 1, 1, 2]
    d_uv = (dirs[..., :2] * hmap.uv_scale)[:, :, None, :]  # [N, R, 1, 2]
    f = torch.addcmul(oz[..., None], s, dz[..., None]) - hmap.sample_uv(torch.addcmul(o_uv, s[..., None], d_uv))
    below = f <= 0  # at or below the surface
    hit = below.any(-1) & valid
    first = below.to(torch.uint8).argmax(-1)
    kb = first.clamp(min=1)[..., None]
    a, b = s.gather(-1, kb - 1)[..., 0], s.gather(-1, kb)[..., 0]

    # Illinois regula falsi inside [a, b] on MuJoCo's triangles: f(a) > 0 >= f(b)
    oxy, dxy = origin[:, None, :2], dirs[..., :2]

    def above(t: torch.Tensor) -> torch.Tensor:
        return (oz + t * dz) - hmap.height_tri(torch.addcmul(oxy, t[..., None], dxy))

    fa, fb = above(a), above(b)
    fa = torch.where(fa > 0, fa, torch.full_like(fa, 1e-6))  # the bilinear bracket may be a hair off
    side = torch.zeros_like(a)
    for _ in range(refine_iters):
        c = b - fb * (b - a) / (fb - fa).clamp(max=-1e-9)
        fc = above(c)
        low = fc <= 0  # the crossing lies in [a, c]
        fa = torch.where(low & (side < 0), fa * 0.5, fa)
        fb = torch.where(~low & (side > 0), fb * 0.5, fb)
        b, fb = torch.where(low, c, b), torch.where(low, fc, fb)
        a, fa = torch.where(low, a, c), torch.where(low, fa, fc)
        side = low.to(a.dtype) * -2.0 + 1.0
    est = b - fb.clamp(max=0) * (b - a) / (fb - fa).clamp(max=-1e-9)
    est = torch.where(first == 0, s_lo, est)  # already touching at the start of the interval
    depth = torch.where(hit, est, torch.full_like(est, far))
    return depth.clamp(near, far)


def gaussian_kernel3(sigma: float = 1.0, device: torch.device | str = "cpu") -> torch.Tensor:
    """[1, 1, 3, 3] normalised Gaussian blur kernel."""
    x = torch.tensor([-1.0, 0.0, 1.0], device=device)
    g = torch.exp(-(x**2) / (2 * sigma**2))
    k = g[:, None] * g[None, :]
    return (k / k.sum()).view(1, 1, 3, 3)


def blur(img: torch.Tensor, kernel: torch.Tensor) -> torch.Tensor:
    """Blur [N, 1, H, W] with a 3x3 kernel, edges replicated."""
    return F.conv2d(F.pad(img, (1, 1, 1, 1), mode="replicate"), kernel)


def normalise(depth: torch.Tensor, near: float, far: float) -> torch.Tensor:
    """Depth (m) -> [0, 1] (near -> 0, far -> 1)."""
    return ((depth - near) / (far - near)).clamp_(0.0, 1.0)


class DepthCamera:
    """The torso depth camera of every env: rays, per-episode noise draws, processing and latency.

    ``render`` takes the camera poses (MuJoCo ``cam_xpos`` [N, 3], ``cam_xmat`` [N, 9]) and returns
    the processed image [N, 1, rows, cols] in [0, 1]; ``raw`` is the last clean depth (m), for tests.
    """

    def __init__(self, cfg: DepthConfig, hmap: HeightMap, num_envs: int, generator: torch.Generator,
                 device: torch.device | str = "cpu"):
        self.cfg = cfg
        self.hmap = hmap
        self.generator = generator
        self.rays = camera_rays(cfg, device)  # [R, 3]
        """[R, 3] kept-pixel ray directions in the camera frame."""
        self.reach = cfg.far * float(torch.linalg.vector_norm(self.rays, dim=-1).max())
        self.kernel = gaussian_kernel3(1.0, device)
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

    def reset(self, ids: torch.Tensor) -> None:
        """Draw the per-episode latency and pose jitter of envs ``ids``."""
        from stages.train.env.rotations import matrix_from_euler_xyz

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

    def cast(self, cam_pos: torch.Tensor, cam_mat: torch.Tensor, jitter: bool = True) -> torch.Tensor:
        """Clean depth [N, rows, cols] (m) from camera poses; with ``jitter`` the per-episode pose errors."""
        rot = cam_mat.reshape(-1, 3, 3).float()
        pos = cam_pos.float()
        if jitter and self.cfg.noise.pose_jitter:
            pos = pos + torch.einsum("nij,nj->ni", rot, self.jitter_pos)
            rot = rot @ self.jitter_rot
        dirs = torch.einsum("nij,rj->nri", rot, self.rays)  # [N, R, 3] world, unit optical-axis component
        d = march(self.hmap, pos, dirs, self.cfg.near, self.cfg.far, self.cfg.coarse_samples,
                  self.cfg.refine_iters, reach=self.reach)
        return d.view(-1, *self.shape)

    def render(self, cam_pos: torch.Tensor, cam_mat: torch.Tensor, fresh: torch.Tensor | None = None) -> torch.Tensor:
        """Processed depth [N, 1, rows, cols] in [0, 1]; envs in ``fresh`` (just reset) skip the latency."""
        from stages.train.env import depth_noise as dn

        cfg, nz, g = self.cfg, self.cfg.noise, self.generator
        raw = self.cast(cam_pos, cam_mat)[:, None]
        self.raw = raw
        d = raw
        if nz.level > 0:
            if nz.edge_artifacts:
                d = dn.edge_artifacts(d, nz.edge_threshold, min(nz.edge_prob * nz.level, 1.0), cfg.far, g)
            if nz.dropout:
                d = dn.dropout(d, min(nz.dropout_prob * nz.level, 1.0), cfg.far, g)
            if nz.gaussian:
                d = dn.gaussian(d, nz.gaussian_std * nz.level, g)
        d = d.clamp(cfg.near, cfg.far)
        if cfg.blur:
            d = blur(d, self.kernel)
        img = normalise(d, cfg.near, cfg.far)
        out = img
        if nz.latency:
            delayed = self.delayed if fresh is None else self.delayed & ~fresh
            out = torch.where(delayed[:, None, None, None], self.previous, img)
        self.previous = img
        return out
