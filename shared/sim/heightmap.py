"""The terrain heightfield as a torch tensor: batched bilinear lookups and height scans, shared by
the height-scan group, the terminations and the spawn heights (shared/heightfield.py is the file
format; this is its sampler; the depth camera ray-casts the same grid in raycast.py)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from shared.heightfield import Heightfield


class HeightMap:
    """Bilinear terrain height h(x, y) over a ``Heightfield``, batched in torch.

    ``height_at`` goes through ``grid_sample`` (one fused C++ kernel) with ``align_corners=True``
    so that sample (i, j) of the grid sits exactly on cell centre ``origin + (i, j) * res``,
    as ``Heightfield.height_at``; points outside are clamped to the edge, also as there.
    (MuJoCo's hfield splits each cell into two triangles instead; on axis-aligned steps, ramps
    and flat patches the two surfaces coincide.)
    """

    def __init__(self, field: Heightfield, device: str | torch.device = "cpu"):
        self.field = field
        """The source heightfield."""
        self.device = torch.device(device)
        ny, nx = field.shape
        self.heights = torch.as_tensor(field.heights, device=self.device).view(1, 1, ny, nx)
        """[1, 1, ny, nx] float32 heights (m)."""
        self.resolution = float(field.resolution)
        self.origin = torch.tensor(field.origin, dtype=torch.float32, device=self.device)
        """[2] world (x, y) of cell [0, 0]."""
        sx, sy = field.size_xy
        # world -> grid_sample's [-1, 1] coordinates: u = x * scale + offset
        self.uv_scale = torch.tensor([2.0 / sx, 2.0 / sy], device=self.device)
        self.uv_offset = -1.0 - self.origin * self.uv_scale
        self.lower = self.origin.clone()
        """[2] world (x, y) of the first cell centre."""
        self.upper = self.origin + torch.tensor([sx, sy], device=self.device)
        """[2] world (x, y) of the last cell centre."""

    def to_uv(self, xy: torch.Tensor) -> torch.Tensor:
        """World (x, y) [..., 2] -> grid_sample coordinates [..., 2]."""
        return xy * self.uv_scale + self.uv_offset

    def sample_uv(self, uv: torch.Tensor) -> torch.Tensor:
        """Heights [...] at grid coordinates uv [..., 2]."""
        shape = uv.shape[:-1]
        grid = uv.reshape(1, 1, -1, 2).to(self.heights.dtype)
        out = F.grid_sample(self.heights, grid, mode="bilinear", padding_mode="border", align_corners=True)
        return out.view(shape)

    def height_at(self, xy: torch.Tensor) -> torch.Tensor:
        """Bilinear terrain heights [...] at world points xy [..., 2]."""
        return self.sample_uv(self.to_uv(xy))

    def scan(self, center_xy: torch.Tensor, yaw: torch.Tensor, pattern: torch.Tensor) -> torch.Tensor:
        """[N, K] heights at ``center_xy`` [N, 2] + R(yaw) ``pattern`` [K, 2]: a height scan.

        The rotation, translation and grid scaling of every point go through one GEMM,
        [K, 3] (px, py, 1) @ [3, N * 2], and the lookup is one ``grid_sample`` over [K, N] points:
        2.5x faster at 256 envs than broadcasting [N, 1] x [K] (small broadcast ops dominate on
        CPU), equal to ``height_at`` on the explicit points to float rounding (tests/test_sim_env.py).
        """
        c, s = torch.cos(yaw), torch.sin(yaw)
        sx, sy = self.uv_scale
        base = self.to_uv(center_xy)  # [N, 2]
        m = torch.stack([torch.stack([c * sx, s * sy], -1), torch.stack([-s * sx, c * sy], -1), base], 0)  # [3, N, 2]
        ones = torch.ones(len(pattern), 1, dtype=pattern.dtype, device=pattern.device)
        uv = (torch.cat([pattern, ones], -1) @ m.reshape(3, -1)).view(1, len(pattern), -1, 2)  # [1, K, N, 2]
        h = F.grid_sample(self.heights, uv.to(self.heights.dtype), mode="bilinear", padding_mode="border",
                          align_corners=True)
        return h[0, 0].T  # [N, K]

    def inside(self, xy: torch.Tensor, margin: float) -> torch.Tensor:
        """[...] bool: xy [..., 2] lies at least ``margin`` inside the grid's extent."""
        return ((xy >= self.lower + margin) & (xy <= self.upper - margin)).all(-1)


def scan_pattern(size_x: float, size_y: float, resolution: float, device: torch.device | str = "cpu") -> torch.Tensor:
    """[K, 2] grid of (x, y) offsets in the base yaw frame, x-major, centred on the base."""
    nx = int(round(size_x / resolution)) + 1
    ny = int(round(size_y / resolution)) + 1
    xs = torch.linspace(-size_x / 2, size_x / 2, nx, device=device)
    ys = torch.linspace(-size_y / 2, size_y / 2, ny, device=device)
    gx, gy = torch.meshgrid(xs, ys, indexing="ij")
    return torch.stack([gx.reshape(-1), gy.reshape(-1)], dim=-1)
