"""Bake the whole grid: every tile's heights into one Heightfield, plus spawn and goals per tile."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.heightfield import Heightfield

from .config import TerrainGenConfig
from .grid import GridLayout
from .tiles import TileBuild, build_tile


@dataclass
class TileRecord:
    """One tile of the baked grid, in world coordinates."""

    row: int
    """Difficulty row."""
    col: int
    """Type column."""
    terrain_type: str
    """Key from TERRAIN_TYPES."""
    difficulty: float
    """d = row / (num_rows - 1)."""
    bounds: tuple[float, float, float, float]
    """World (x_min, x_max, y_min, y_max)."""
    spawn: tuple[float, float, float, float]
    """(x, y, z, yaw): the tile centre on its flat platform, z = terrain height, facing goal 0 (+x)."""
    goals: list[tuple[float, float, float]]
    """(x, y, z) of the flat goal patches on the goal ring: +x, +y, -x, -y of the spawn."""
    build: TileBuild
    """What the tile builder made (params, boxes)."""

    @property
    def center(self) -> tuple[float, float]:
        """World (x, y) of the tile centre."""
        x0, x1, y0, y1 = self.bounds
        return ((x0 + x1) / 2, (y0 + y1) / 2)


@dataclass
class BakedTerrain:
    """The baked grid."""

    layout: GridLayout
    """Where tiles sit."""
    heightfield: Heightfield
    """All tiles plus the border."""
    tiles: list[TileRecord]
    """Row-major: tiles[row * num_cols + col]."""

    def tile(self, row: int, col: int) -> TileRecord:
        """The tile at (row, col)."""
        return self.tiles[row * self.layout.num_cols + col]

    def tile_heights(self, row: int, col: int) -> np.ndarray:
        """float32 [n, n] view of one tile's cells."""
        sy, sx = self.layout.tile_slices(row, col)
        return self.heightfield.heights[sy, sx]


def tile_rng(seed: int, row: int, col: int) -> np.random.Generator:
    """A tile's own random stream: independent of the other tiles and of the bake order."""
    return np.random.default_rng(np.random.SeedSequence([seed, row, col]))


def bake(cfg: TerrainGenConfig) -> BakedTerrain:
    """Build every tile of the grid ``cfg`` describes."""
    layout = GridLayout.from_config(cfg)
    heights = np.zeros(layout.shape, dtype=np.float32)  # [ny, nx]
    builds: list[tuple[int, int, str, float, TileBuild]] = []
    for row in range(layout.num_rows):
        d = layout.difficulty(row)
        for col, terrain_type in enumerate(layout.column_types):
            build = build_tile(cfg, terrain_type, d, layout, tile_rng(cfg.seed, row, col))
            sy, sx = layout.tile_slices(row, col)
            heights[sy, sx] = build.heights + 0.0  # + 0.0 turns -0.0 into 0.0
            builds.append((row, col, terrain_type, d, build))
    hf = Heightfield(heights, layout.resolution, layout.origin)
    goal_offset = cfg.tile_size / 2 - cfg.goal_ring / 2  # goals sit mid-ring
    directions = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    tiles = []
    for row, col, terrain_type, d, build in builds:
        cx, cy = layout.tile_center(row, col)
        goal_xy = np.array([cx, cy]) + goal_offset * directions  # [4, 2]
        goal_z = hf.height_at(goal_xy[:, 0], goal_xy[:, 1])
        spawn_z = float(hf.height_at(cx, cy))
        tiles.append(TileRecord(
            row=row, col=col, terrain_type=terrain_type, difficulty=d, bounds=layout.tile_bounds(row, col),
            spawn=(cx, cy, spawn_z, 0.0),
            goals=[(float(x), float(y), float(z)) for (x, y), z in zip(goal_xy, goal_z, strict=True)],
            build=build))
    return BakedTerrain(layout=layout, heightfield=hf, tiles=tiles)
