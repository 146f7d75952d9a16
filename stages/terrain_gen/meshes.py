"""Triangle meshes of the heightfield (trimesh, GLB): the whole grid and one per tile.

Vertices sit on cell centres, as in MuJoCo's hfield, so the mesh and the hfield
are the same surface. Runs of coplanar quads along x (flat ground, treads, box
tops, slope faces) merge into one quad, which keeps the files small; the outer
vertex rows move out half a cell so the mesh spans the exact tile or grid bounds
(those edges are always flat ground).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import trimesh

from shared.heightfield import Heightfield

from .bake import BakedTerrain

_PLANAR_TOL = 1e-6
"""Height-difference tolerance (m) for merging quads; above float32 rounding of heights, far below any feature."""


def surface_mesh(heights: np.ndarray, x: np.ndarray, y: np.ndarray) -> trimesh.Trimesh:
    """Mesh of heights [m, k] at vertex coordinates x [k], y [m], quads merged along x where coplanar."""
    h = np.asarray(heights, dtype=np.float64)
    m, k = h.shape
    d_lo = h[:-1, 1:] - h[:-1, :-1]  # [m-1, k-1] x-step along each quad's lower edge
    d_hi = h[1:, 1:] - h[1:, :-1]  # [m-1, k-1] and along its upper edge
    planar = np.abs(d_lo - d_hi) < _PLANAR_TOL
    same_as_left = np.zeros_like(planar)
    same_as_left[:, 1:] = planar[:, 1:] & planar[:, :-1] & (np.abs(d_lo[:, 1:] - d_lo[:, :-1]) < _PLANAR_TOL)
    start = ~same_as_left.ravel()  # every row's first quad starts a run
    first = np.flatnonzero(start)
    last = np.append(first[1:], start.size) - 1
    j, i0 = np.divmod(first, k - 1)
    i1 = last % (k - 1) + 1  # vertex column right of the run's last quad
    v00, v01 = j * k + i0, j * k + i1
    v10, v11 = v00 + k, v01 + k
    faces = np.concatenate([np.stack([v00, v01, v11], 1), np.stack([v00, v11, v10], 1)])  # counter-clockwise: +z up
    used, faces = np.unique(faces, return_inverse=True)
    faces = faces.reshape(-1, 3)
    jj, ii = np.divmod(used, k)
    vertices = np.stack([x[ii], y[jj], h.ravel()[used]], 1)
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)


def _edge_coords(start: float, count: int, resolution: float) -> np.ndarray:
    """Cell-centre coordinates with the first and last moved out half a cell to the bounds."""
    c = start + np.arange(count) * resolution
    c[0] -= resolution / 2
    c[-1] += resolution / 2
    return c


def grid_mesh(hf: Heightfield) -> trimesh.Trimesh:
    """The whole heightfield, border included."""
    ny, nx = hf.shape
    return surface_mesh(hf.heights, _edge_coords(hf.origin[0], nx, hf.resolution),
                        _edge_coords(hf.origin[1], ny, hf.resolution))


def tile_mesh(baked: BakedTerrain, row: int, col: int) -> trimesh.Trimesh:
    """One tile in world coordinates, spanning exactly its bounds."""
    layout, hf = baked.layout, baked.heightfield
    sy, sx = layout.tile_slices(row, col)
    x0 = hf.origin[0] + sx.start * hf.resolution
    y0 = hf.origin[1] + sy.start * hf.resolution
    n = layout.tile_cells
    return surface_mesh(hf.heights[sy, sx], _edge_coords(x0, n, hf.resolution), _edge_coords(y0, n, hf.resolution))


def glb_bytes(mesh: trimesh.Trimesh) -> bytes:
    """Binary glTF of a mesh (no timestamps, so byte-deterministic)."""
    buf = io.BytesIO()
    mesh.export(buf, file_type="glb")
    return buf.getvalue()


def tile_mesh_name(baked: BakedTerrain, row: int, col: int) -> str:
    """File name of a tile's mesh, e.g. ``r03_c04_up_stairs.glb``."""
    return f"r{row:02d}_c{col:02d}_{baked.tile(row, col).terrain_type}.glb"


def write_meshes(baked: BakedTerrain, out_dir: Path, progress=None) -> list[Path]:
    """``out_dir/terrain.glb`` and ``out_dir/tiles/<tile>.glb``; returns the paths written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "tiles").mkdir(exist_ok=True)
    paths = [out_dir / "terrain.glb"]
    paths[0].write_bytes(glb_bytes(grid_mesh(baked.heightfield)))
    if progress is not None:
        progress.advance()
    for t in baked.tiles:
        p = out_dir / "tiles" / tile_mesh_name(baked, t.row, t.col)
        p.write_bytes(glb_bytes(tile_mesh(baked, t.row, t.col)))
        paths.append(p)
        if progress is not None:
            progress.advance()
    return paths
