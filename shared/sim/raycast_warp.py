"""The depth ray march of ``raycast.py`` as Warp kernels, for the warp backend (rays on the device).

Line for line the numba kernel's algorithm, in float64 as there: the two-level DDA over blocks of
BLOCK x BLOCK cells and their cells, MuJoCo's two triangles per cell, the exact linear root on the
first piece whose "ray height - surface height" turns <= 0, flat blocks hit as planes. Same inputs
(``raycast.terrain_blocks``), same outputs (depth along the optical axis in [near, far], misses read
``far``), so the two agree to rounding (tested: identical hit/miss, depth within 1e-4 m).
"""

from __future__ import annotations

import warp as wp

from shared.sim.raycast import BLOCK

F = wp.float64
_INF = wp.constant(wp.float64(1e30))
_B = wp.constant(BLOCK)
_BF = wp.constant(wp.float64(BLOCK))


@wp.func
def _above(corners: wp.array4d[wp.float32], bj: int, bi: int, i: int, j: int, u: F, v: F, z: F) -> F:
    """Ray height z minus the surface height at grid point (u, v), inside local cell (i, j) of block (bj, bi)."""
    tx = wp.min(wp.max(u - F(i), F(0.0)), F(1.0))
    ty = wp.min(wp.max(v - F(j), F(0.0)), F(1.0))
    h00 = corners[bj, bi, j, i]
    h10 = corners[bj, bi, j, i + 1]
    h01 = corners[bj, bi, j + 1, i]
    h11 = corners[bj, bi, j + 1, i + 1]
    surf = F(0.0)
    if tx >= ty:  # triangle (i, j), (i+1, j), (i+1, j+1)
        surf = F(h00) + tx * F(h10 - h00) + ty * F(h11 - h10)
    else:  # triangle (i, j), (i, j+1), (i+1, j+1)
        surf = F(h00) + ty * F(h01 - h00) + tx * F(h11 - h01)
    return z - surf


@wp.func
def _first_crossing(f0: F, s0: F, f1: F, s1: F) -> F:
    """Root of the linear piece from (s0, f0 > 0) to (s1, f1 <= 0)."""
    if f0 > f1:
        return s0 + f0 / (f0 - f1) * (s1 - s0)
    return s1


@wp.func
def _cells(corners: wp.array4d[wp.float32], bj: int, bi: int, ni: int, nj: int, u0: F, v0: F, z0: F, du: F,
           dv: F, dz: F, iu: F, iv: F, iuv: F, sa: F, sb: F) -> F:
    """First hit in [sa, sb] among the ni x nj cells of block (bj, bi), or -1 (``raycast._cells``)."""
    i = wp.min(wp.max(int(wp.floor(u0 + sa * du)), 0), ni - 1)
    j = wp.min(wp.max(int(wp.floor(v0 + sa * dv)), 0), nj - 1)
    si = 1
    ei = 1
    if du <= F(0.0):
        si = -1
        ei = 0
    sj = 1
    ej = 1
    if dv <= F(0.0):
        sj = -1
        ej = 0
    tu = _INF
    if du != F(0.0):
        tu = (F(i + ei) - u0) * iu  # s of the next cell edge along u
    tv = _INF
    if dv != F(0.0):
        tv = (F(j + ej) - v0) * iv
    su = wp.abs(iu)
    sv = wp.abs(iv)
    s = sa
    f = _above(corners, bj, bi, i, j, u0 + s * du, v0 + s * dv, z0 + s * dz)
    if f <= F(0.0):
        return s
    while s < sb:
        s_end = wp.min(wp.min(tu, tv), sb)
        if du != dv:  # the path may cross the cell's diagonal u - i = v - j inside the piece
            sd = (F(i - j) - (u0 - v0)) * iuv
            if s < sd and sd < s_end:
                fd = _above(corners, bj, bi, i, j, u0 + sd * du, v0 + sd * dv, z0 + sd * dz)
                if fd <= F(0.0):
                    return _first_crossing(f, s, fd, sd)
                f = fd
                s = sd
        fe = _above(corners, bj, bi, i, j, u0 + s_end * du, v0 + s_end * dv, z0 + s_end * dz)
        if fe <= F(0.0):
            return _first_crossing(f, s, fe, s_end)
        f = fe  # the surface is continuous: the next cell starts from this value
        s = s_end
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
    return F(-1.0)


@wp.func
def _cast(corners: wp.array4d[wp.float32], low: wp.array2d[wp.float32], top: wp.array2d[wp.float32], ny: int,
          nx: int, hmax: F, u0: F, v0: F, z0: F, du: F, dv: F, dz: F, near: F, far: F) -> F:
    """Depth of one ray (grid units in u, v; metres in z) or ``far`` on a miss (``raycast._cast``)."""
    iu = _INF
    if du != F(0.0):
        iu = F(1.0) / du
    iv = _INF
    if dv != F(0.0):
        iv = F(1.0) / dv
    iuv = _INF
    if du != dv:
        iuv = F(1.0) / (du - dv)
    s0 = near
    s1 = far
    # clip to the grid's extent and to the terrain's height range
    if du != F(0.0):
        a = (F(0.0) - u0) * iu
        b = (F(nx - 1) - u0) * iu
        s0 = wp.max(s0, wp.min(a, b))
        s1 = wp.min(s1, wp.max(a, b))
    elif u0 < F(0.0) or u0 > F(nx - 1):
        return far
    if dv != F(0.0):
        a = (F(0.0) - v0) * iv
        b = (F(ny - 1) - v0) * iv
        s0 = wp.max(s0, wp.min(a, b))
        s1 = wp.min(s1, wp.max(a, b))
    elif v0 < F(0.0) or v0 > F(ny - 1):
        return far
    iz = F(0.0)
    if dz < F(0.0):
        iz = F(1.0) / dz
        s0 = wp.max(s0, (hmax - z0) * iz)  # above hmax the ray cannot hit
    elif z0 + s0 * dz > hmax:
        return far
    if s0 >= s1:
        return far
    nby = top.shape[0]
    nbx = top.shape[1]
    bi = wp.min(wp.max(int(wp.floor((u0 + s0 * du) / _BF)), 0), nbx - 1)
    bj = wp.min(wp.max(int(wp.floor((v0 + s0 * dv) / _BF)), 0), nby - 1)
    si = 1
    ei = 1
    if du <= F(0.0):
        si = -1
        ei = 0
    sj = 1
    ej = 1
    if dv <= F(0.0):
        sj = -1
        ej = 0
    tu = _INF
    if du != F(0.0):
        tu = (F((bi + ei) * _B) - u0) * iu  # s of the next block edge along u
    tv = _INF
    if dv != F(0.0):
        tv = (F((bj + ej) * _B) - v0) * iv
    su = wp.abs(_BF * iu)
    sv = wp.abs(_BF * iv)
    s = s0
    while s < s1:
        s_end = wp.min(wp.min(tu, tv), s1)
        t = F(top[bj, bi])
        lowest = s
        if dz < F(0.0):
            lowest = s_end
        if z0 + lowest * dz <= t:  # the ray's lowest point in this block is below its top
            sa = s
            if dz < F(0.0):  # a descending ray can only hit once it is below the block's top
                sa = wp.max(s, (t - z0) * iz)
            if F(low[bj, bi]) == t:
                # a flat block is the plane z = top: sa is the hit
                return wp.max(sa, near)
            ni = wp.min(_B, nx - 1 - bi * _B)
            nj = wp.min(_B, ny - 1 - bj * _B)
            hit = _cells(corners, bj, bi, ni, nj, u0 - F(bi * _B), v0 - F(bj * _B), z0, du, dv, dz, iu, iv, iuv,
                         sa, s_end)
            if hit >= F(0.0):
                return wp.max(hit, near)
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


@wp.kernel
def reach_top(top: wp.array2d[wp.float32], pos: wp.array2d[F], origin_x: F, origin_y: F, inv: F, w: int,
              hi: wp.array[F]):
    """hi[n]: the top of the blocks env n's rays can reach (within w blocks of the camera), plus 1e-4."""
    n = wp.tid()
    nby = top.shape[0]
    nbx = top.shape[1]
    ci = int(wp.floor((pos[n, 0] - origin_x) * inv / _BF))
    cj = int(wp.floor((pos[n, 1] - origin_y) * inv / _BF))
    t = F(-1e30)
    for bj in range(wp.max(cj - w, 0), wp.min(cj + w, nby - 1) + 1):
        for bi in range(wp.max(ci - w, 0), wp.min(ci + w, nbx - 1) + 1):
            t = wp.max(t, F(top[bj, bi]))
    hi[n] = t + F(1e-4)


@wp.kernel
def cast_depth(corners: wp.array4d[wp.float32], low: wp.array2d[wp.float32], top: wp.array2d[wp.float32], ny: int,
               nx: int, origin_x: F, origin_y: F, inv: F, pos: wp.array2d[F], rot: wp.array3d[F],
               rays: wp.array2d[F], hi: wp.array[F], near: F, far: F, out: wp.array2d[wp.float32]):
    """out[n, r] (float32): depth of ray r of env n (``raycast.cast_depth``; hi from ``reach_top``)."""
    n, r = wp.tid()
    cx = rays[r, 0]
    cy = rays[r, 1]
    cz = rays[r, 2]
    dx = rot[n, 0, 0] * cx + rot[n, 0, 1] * cy + rot[n, 0, 2] * cz
    dy = rot[n, 1, 0] * cx + rot[n, 1, 1] * cy + rot[n, 1, 2] * cz
    dz = rot[n, 2, 0] * cx + rot[n, 2, 1] * cy + rot[n, 2, 2] * cz
    u0 = (pos[n, 0] - origin_x) * inv
    v0 = (pos[n, 1] - origin_y) * inv
    out[n, r] = wp.float32(_cast(corners, low, top, ny, nx, hi[n], u0, v0, pos[n, 2], dx * inv, dy * inv, dz, near,
                                 far))
