"""Batched ray casting of the terrain heightfield: one numba kernel for every ray of every env.

The surface is MuJoCo's: each grid cell (i, j) is split into two triangles along its
(i, j)-(i+1, j+1) diagonal, as mj_rayHfield does, so along a ray's horizontal path the surface
height is piecewise linear, with breakpoints where the path crosses a cell edge or a diagonal.
The march walks those pieces in order, near to far (a 2D DDA), and the first piece on which
"ray height - surface height" goes from positive to <= 0 holds the hit, found exactly by linear
interpolation (no bisection needed). To skip the pieces far above the terrain, the walk runs on two
levels: a DDA over blocks of BLOCK x BLOCK cells tests the ray against each block's maximum height
and walks a block's cells only below it; a flat block (min = max) is a plane, hit directly.
Each block's corner heights are stored together (``TerrainBlocks``), so a ray touches a few cache
lines. Outside the grid there is no ground (as in MuJoCo); rays that hit nothing read ``far``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from shared.sim import numba_threads  # noqa: F401  (threading layer, before any kernel runs)

BLOCK = 8
"""Cells per side of the coarse blocks (0.4 m at terrain_gen's 5 cm grid)."""
_INF = 1e30


class TerrainBlocks(NamedTuple):
    """A heightfield cut into blocks of BLOCK x BLOCK cells, for ``cast_depth``."""

    corners: np.ndarray
    """[by, bx, BLOCK+1, BLOCK+1] float32 corner heights of each block's cells (edge-padded)."""
    low: np.ndarray
    """[by, bx] float32 lowest corner of each block."""
    top: np.ndarray
    """[by, bx] float32 highest corner of each block."""
    shape: tuple[int, int]
    """(ny, nx) of the source grid."""


def terrain_blocks(heights: np.ndarray) -> TerrainBlocks:
    """Cut heights [ny, nx] (row j is y) into ``TerrainBlocks``; blocks are ceil((n-1)/BLOCK) per axis."""
    h = np.asarray(heights, dtype=np.float32)
    ny, nx = h.shape
    by, bx = -(-(ny - 1) // BLOCK), -(-(nx - 1) // BLOCK)
    pad = np.pad(h, ((0, by * BLOCK + 1 - ny), (0, bx * BLOCK + 1 - nx)), mode="edge")
    # block (bj, bi) holds rows bj*B .. bj*B+B and columns bi*B .. bi*B+B (shared edges repeated)
    view = np.lib.stride_tricks.sliding_window_view(pad, (BLOCK + 1, BLOCK + 1))[::BLOCK, ::BLOCK]
    corners = np.ascontiguousarray(view)  # [by, bx, B+1, B+1]
    return TerrainBlocks(corners, corners.min(axis=(2, 3)), corners.max(axis=(2, 3)), (ny, nx))


@numba.njit(fastmath=True, cache=True, inline="always")
def _above(c, i, j, u, v, z):
    """Ray height z minus the surface height at grid point (u, v), inside local cell (i, j) of corners c."""
    tx = min(max(u - i, 0.0), 1.0)
    ty = min(max(v - j, 0.0), 1.0)
    h00 = c[j, i]
    h10 = c[j, i + 1]
    h01 = c[j + 1, i]
    h11 = c[j + 1, i + 1]
    if tx >= ty:  # triangle (i, j), (i+1, j), (i+1, j+1)
        surf = h00 + tx * (h10 - h00) + ty * (h11 - h10)
    else:  # triangle (i, j), (i, j+1), (i+1, j+1)
        surf = h00 + ty * (h01 - h00) + tx * (h11 - h01)
    return z - surf


@numba.njit(fastmath=True, cache=True, inline="always")
def _first_crossing(f0, s0, f1, s1):
    """Root of the linear piece from (s0, f0 > 0) to (s1, f1 <= 0)."""
    return s0 + f0 / (f0 - f1) * (s1 - s0) if f0 > f1 else s1


@numba.njit(fastmath=True, cache=True, inline="always")
def _cells(c, ni, nj, u0, v0, z0, du, dv, dz, iu, iv, iuv, sa, sb):
    """First hit in [sa, sb] among the ni x nj cells of one block's corners c, or -1.

    (u0, v0) is the ray origin in the block's cell units; iu, iv, iuv = 1/du, 1/dv, 1/(du-dv).
    """
    i = min(max(int(math.floor(u0 + sa * du)), 0), ni - 1)
    j = min(max(int(math.floor(v0 + sa * dv)), 0), nj - 1)
    si = 1 if du > 0 else -1
    sj = 1 if dv > 0 else -1
    tu = ((i + (du > 0)) - u0) * iu if du != 0 else _INF  # s of the next cell edge along u
    tv = ((j + (dv > 0)) - v0) * iv if dv != 0 else _INF
    su, sv = abs(iu), abs(iv)
    s = sa
    f = _above(c, i, j, u0 + s * du, v0 + s * dv, z0 + s * dz)
    if f <= 0:
        return s
    while s < sb:
        s_end = min(tu, tv, sb)
        if du != dv:  # the path may cross the cell's diagonal u - i = v - j inside the piece
            sd = ((i - j) - (u0 - v0)) * iuv
            if s < sd < s_end:
                fd = _above(c, i, j, u0 + sd * du, v0 + sd * dv, z0 + sd * dz)
                if fd <= 0:
                    return _first_crossing(f, s, fd, sd)
                f, s = fd, sd
        fe = _above(c, i, j, u0 + s_end * du, v0 + s_end * dv, z0 + s_end * dz)
        if fe <= 0:
            return _first_crossing(f, s, fe, s_end)
        f, s = fe, s_end  # the surface is continuous: the next cell starts from this value
        if tu <= tv:
            i += si
            tu += su
            if i < 0 or i >= ni:
                break
        else:
            j += sj
            tv += sv
            if j < 0 or j >= nj:
                break
    return -1.0


@numba.njit(fastmath=True, cache=True, inline="always")
def _cast(corners, low, top, ny, nx, hmax, u0, v0, z0, du, dv, dz, near, far):
    """Depth of one ray (grid units in u, v; metres in z; s = depth) or ``far`` on a miss.

    hmax bounds the terrain height wherever this ray can reach.
    """
    iu = 1.0 / du if du != 0 else _INF
    iv = 1.0 / dv if dv != 0 else _INF
    iuv = 1.0 / (du - dv) if du != dv else _INF
    s0, s1 = near, far
    # clip to the grid's extent and to the terrain's height range
    if du != 0:
        a, b = (0.0 - u0) * iu, ((nx - 1) - u0) * iu
        s0, s1 = max(s0, min(a, b)), min(s1, max(a, b))
    elif u0 < 0 or u0 > nx - 1:
        return far
    if dv != 0:
        a, b = (0.0 - v0) * iv, ((ny - 1) - v0) * iv
        s0, s1 = max(s0, min(a, b)), min(s1, max(a, b))
    elif v0 < 0 or v0 > ny - 1:
        return far
    iz = 1.0 / dz if dz < 0 else 0.0
    if dz < 0:
        s0 = max(s0, (hmax - z0) * iz)  # above hmax the ray cannot hit
    elif z0 + s0 * dz > hmax:
        return far
    if s0 >= s1:
        return far
    nby, nbx = top.shape
    bi = min(max(int(math.floor((u0 + s0 * du) / BLOCK)), 0), nbx - 1)
    bj = min(max(int(math.floor((v0 + s0 * dv) / BLOCK)), 0), nby - 1)
    si = 1 if du > 0 else -1
    sj = 1 if dv > 0 else -1
    tu = ((bi + (du > 0)) * BLOCK - u0) * iu if du != 0 else _INF  # s of the next block edge along u
    tv = ((bj + (dv > 0)) * BLOCK - v0) * iv if dv != 0 else _INF
    su, sv = abs(BLOCK * iu), abs(BLOCK * iv)
    s = s0
    while s < s1:
        s_end = min(tu, tv, s1)
        t = top[bj, bi]
        if z0 + (s_end if dz < 0 else s) * dz <= t:  # the ray's lowest point in this block is below its top
            # a descending ray can only hit once it is below the block's top
            sa = max(s, (t - z0) * iz) if dz < 0 else s
            if low[bj, bi] == t:
                # a flat block is the plane z = top: sa is the hit (the slanted cells that lead up
                # to it belong to the neighbouring blocks, which the ray crossed above the surface)
                return max(sa, near)
            ni, nj = min(BLOCK, nx - 1 - bi * BLOCK), min(BLOCK, ny - 1 - bj * BLOCK)
            hit = _cells(corners[bj, bi], ni, nj, u0 - bi * BLOCK, v0 - bj * BLOCK, z0, du, dv, dz, iu, iv, iuv,
                         sa, s_end)
            if hit >= 0:
                return max(hit, near)
        s = s_end
        if tu <= tv:
            bi += si
            tu += su
            if bi < 0 or bi >= nbx:
                break
        else:
            bj += sj
            tv += sv
            if bj < 0 or bj >= nby:
                break
    return far


@numba.njit(parallel=True, fastmath=True, cache=True)
def cast_depth(corners, low, top, ny, nx, origin_x, origin_y, resolution, pos, rot, rays, near, far, out):
    """Fill out[n, r] (float32) with the depth of ray r of env n against the heightfield.

    (corners, low, top, (ny, nx)) is ``terrain_blocks(heights)`` of heights [ny, nx] (row j is y)
    whose sample [0, 0] sits at world (origin_x, origin_y), resolution the cell size (m);
    pos [N, 3] camera positions and rot [N, 3, 3] camera-to-world rotations (float64); rays [R, 3]
    camera-frame directions with unit optical-axis component, so the ray parameter is the distance
    to the image plane; near <= depth <= far.
    """
    n_env, n_ray = pos.shape[0], rays.shape[0]
    nby, nbx = top.shape
    inv = 1.0 / resolution
    reach = 0.0  # horizontal reach of the longest ray (m)
    for r in range(n_ray):
        reach = max(reach, far * math.sqrt(rays[r, 0] ** 2 + rays[r, 1] ** 2 + rays[r, 2] ** 2))
    w = int(math.ceil(reach * inv / BLOCK)) + 1
    # per env, the top of the blocks its rays can reach: a ray's march starts below it
    hi = np.empty(n_env)
    for n in numba.prange(n_env):
        ci = int(math.floor((pos[n, 0] - origin_x) * inv / BLOCK))
        cj = int(math.floor((pos[n, 1] - origin_y) * inv / BLOCK))
        t = -_INF
        for bj in range(max(cj - w, 0), min(cj + w, nby - 1) + 1):
            for bi in range(max(ci - w, 0), min(ci + w, nbx - 1) + 1):
                t = max(t, top[bj, bi])
        hi[n] = t + 1e-4
    for k in numba.prange(n_env * n_ray):
        n = k // n_ray
        r = k - n * n_ray
        cx, cy, cz = rays[r, 0], rays[r, 1], rays[r, 2]
        dx = rot[n, 0, 0] * cx + rot[n, 0, 1] * cy + rot[n, 0, 2] * cz
        dy = rot[n, 1, 0] * cx + rot[n, 1, 1] * cy + rot[n, 1, 2] * cz
        dz = rot[n, 2, 0] * cx + rot[n, 2, 1] * cy + rot[n, 2, 2] * cz
        u0 = (pos[n, 0] - origin_x) * inv
        v0 = (pos[n, 1] - origin_y) * inv
        out[n, r] = _cast(corners, low, top, ny, nx, hi[n], u0, v0, pos[n, 2], dx * inv, dy * inv, dz, near, far)
