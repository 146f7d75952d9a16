"""Where tiles sit: column types, difficulty per row, tile cells and world coordinates.

The grid (tiles plus border) is centred on the world origin. Columns run along +x,
difficulty rows along +y; cell ``[j, i]`` of the heightfield is centred at
``origin + (i, j) * resolution``, so tile edges and tile centres fall on cell edges.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .config import TERRAIN_TYPES, TerrainGenConfig


def allocate_columns(proportions: dict[str, float], num_cols: int) -> tuple[str, ...]:
    """Type of every column: largest-remainder shares of ``num_cols``, grouped in TERRAIN_TYPES order."""
    types = [t for t in TERRAIN_TYPES if proportions.get(t, 0.0) > 0]
    weights = np.array([proportions[t] for t in types], dtype=np.float64)
    quota = weights / weights.sum() * num_cols
    counts = np.floor(quota).astype(int)
    # every used type gets a column before any gets a second (config checks there are enough)
    counts = np.maximum(counts, 1)
    while counts.sum() > num_cols:
        over = np.flatnonzero(counts > 1)
        counts[over[np.argmin((quota - counts)[over])]] -= 1
    while counts.sum() < num_cols:
        counts[np.argmax(quota - counts)] += 1  # ties go to the earlier type
    return tuple(t for t, k in zip(types, counts, strict=True) for _ in range(k))


@dataclass(frozen=True)
class GridLayout:
    """Geometry of the whole terrain grid in cells and metres."""

    column_types: tuple[str, ...]
    """Terrain type of each column."""
    num_rows: int
    """Difficulty rows."""
    tile_cells: int
    """Cells along one tile side (even)."""
    border_cells: int
    """Cells of flat border on each side."""
    resolution: float
    """Cell size (m)."""

    @classmethod
    def from_config(cls, cfg: TerrainGenConfig) -> GridLayout:
        """The layout ``cfg`` describes."""
        return cls(column_types=allocate_columns(cfg.proportions, cfg.num_cols), num_rows=cfg.num_rows,
                   tile_cells=round(cfg.tile_size / cfg.resolution),
                   border_cells=round(cfg.border_width / cfg.resolution), resolution=cfg.resolution)

    @property
    def num_cols(self) -> int:
        """Type columns."""
        return len(self.column_types)

    @property
    def tile_size(self) -> float:
        """Tile side (m)."""
        return self.tile_cells * self.resolution

    @property
    def shape(self) -> tuple[int, int]:
        """Heightfield (ny, nx)."""
        return (2 * self.border_cells + self.num_rows * self.tile_cells,
                2 * self.border_cells + self.num_cols * self.tile_cells)

    @property
    def extent(self) -> tuple[float, float]:
        """Outer size of the grid including the border (x, y) in metres."""
        ny, nx = self.shape
        return (nx * self.resolution, ny * self.resolution)

    @property
    def origin(self) -> tuple[float, float]:
        """World (x, y) of the centre of cell [0, 0]."""
        ex, ey = self.extent
        return (-ex / 2 + self.resolution / 2, -ey / 2 + self.resolution / 2)

    def difficulty(self, row: int) -> float:
        """d in [0, 1] of a row."""
        return row / (self.num_rows - 1) if self.num_rows > 1 else 0.0

    def tile_slices(self, row: int, col: int) -> tuple[slice, slice]:
        """(y, x) index slices of a tile's cells in the heightfield."""
        j0 = self.border_cells + row * self.tile_cells
        i0 = self.border_cells + col * self.tile_cells
        return slice(j0, j0 + self.tile_cells), slice(i0, i0 + self.tile_cells)

    def tile_bounds(self, row: int, col: int) -> tuple[float, float, float, float]:
        """World (x_min, x_max, y_min, y_max) of a tile."""
        ex, ey = self.extent
        x0 = -ex / 2 + (self.border_cells + col * self.tile_cells) * self.resolution
        y0 = -ey / 2 + (self.border_cells + row * self.tile_cells) * self.resolution
        return (x0, x0 + self.tile_size, y0, y0 + self.tile_size)

    def tile_center(self, row: int, col: int) -> tuple[float, float]:
        """World (x, y) of a tile's centre."""
        x0, x1, y0, y1 = self.tile_bounds(row, col)
        return ((x0 + x1) / 2, (y0 + y1) / 2)

    @cached_property
    def local_axis(self) -> np.ndarray:
        """[n] tile-local coordinate of cell centres along one side, centre at 0 (m)."""
        n = self.tile_cells
        return (np.arange(n) - n / 2 + 0.5) * self.resolution

    @cached_property
    def chebyshev(self) -> np.ndarray:
        """[n, n] max(|u|, |v|) of every tile cell centre: the ring radius square pyramids use (m)."""
        a = np.abs(self.local_axis)
        return np.maximum(a[None, :], a[:, None])

    @cached_property
    def ring(self) -> np.ndarray:
        """int [n, n] square-ring index of every tile cell: ring m lies m..m+1 cells from the centre."""
        n = self.tile_cells
        i = np.arange(n)
        r = np.where(i >= n // 2, i - n // 2, n // 2 - 1 - i)
        return np.maximum(r[None, :], r[:, None])
