"""The terrain heightfield as a torch tensor: batched bilinear lookups, height scans and
per-region height bounds, shared by the depth ray march, the height-scan group and the
terminations (shared/heightfield.py is the file format; this is its sampler)."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from shared.heightfield import Heightfield


class HeightMap:
    """Bilinear terrain height h(x, y) over a ``Heightfield``, batched in torch.

    ``height_at`` goes through ``grid_sample`` (one fused C++ kernel) with ``align_corners=True``
    so that sample (i, j) of the grid sits exactly on cell centre ``origin + (i, j) * res``,
    as ``Heightfield.height_at``; points outside are clamped to the edge, also as there.
    MuJoCo's hfield splits each cell into two triangles instead; ``height_tri`` evaluates
    those (slower, gathers) for the final ray hits. On axis-aligned steps, ramps and flat
    patches the two surfaces coincide; elsewhere they differ by at most a quarter of the
    cell's twist h00 - h10 - h01 + h11.
    """

    def __init__(self, field: Heightfield, device: str | torch.device = "cpu", block: float = 0.5):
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
        # coarse block maps for conservative height bounds (ray march brackets)
        k = max(1, int(round(block / self.resolution)))
        self.block_cells = k
        self.block = k * self.resolution
        """Side (m) of one block of the bound maps."""
        self.block_max = F.max_pool2d(self.heights, k, k, ceil_mode=True)[0, 0]
        """[bny, bnx] max height of each block."""
        self.block_min = -F.max_pool2d(-self.heights, k, k, ceil_mode=True)[0, 0]
        """[bny, bnx] min height of each block."""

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

    def height_tri(self, xy: torch.Tensor) -> torch.Tensor:
        """Terrain heights [...] at xy [..., 2] on MuJoCo's hfield triangles (exact, for ray hits).

        Cell (i, j) is split along its (i, j)-(i+1, j+1) diagonal, as in mj_rayHfield.
        """
        ny, nx = self.heights.shape[-2:]
        f = (xy - self.origin) / self.resolution
        fx = f[..., 0].clamp(0, nx - 1)
        fy = f[..., 1].clamp(0, ny - 1)
        i0 = fx.floor().clamp_(max=nx - 2)
        j0 = fy.floor().clamp_(max=ny - 2)
        tx, ty = fx - i0, fy - j0
        idx = j0.long() * nx + i0.long()
        h = self.heights.view(-1)
        h00, h10, h01, h11 = h[idx], h[idx + 1], h[idx + nx], h[idx + nx + 1]
        lower = h00 + tx * (h10 - h00) + ty * (h11 - h10)  # triangle (i,j), (i+1,j+1), (i+1,j): tx >= ty
        upper = h00 + ty * (h01 - h00) + tx * (h11 - h01)  # triangle (i,j), (i+1,j+1), (i,j+1)
        return torch.where(tx >= ty, lower, upper)

    def bounds(self, xy: torch.Tensor, radius: float) -> tuple[torch.Tensor, torch.Tensor]:
        """(min, max) terrain height [N] within a square of half-side ``radius`` around xy [N, 2].

        Conservative: taken over whole blocks, widened by one block for interpolation.
        """
        n = int(math.ceil(radius / self.block)) + 1
        offs = torch.arange(-n, n + 1, device=self.device)
        cell = ((xy - self.origin) / self.block).floor().long()  # [N, 2] block index
        bny, bnx = self.block_max.shape
        ix = (cell[:, 0:1] + offs).clamp_(0, bnx - 1)  # [N, W]
        iy = (cell[:, 1:2] + offs).clamp_(0, bny - 1)
        flat = (iy[:, :, None] * bnx + ix[:, None, :]).reshape(len(xy), -1)  # [N, W*W]
        hmax = self.block_max.reshape(-1)[flat].amax(-1)
        hmin = self.block_min.reshape(-1)[flat].amin(-1)
        return hmin, hmax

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
