"""The tile table the env spawns from: terrain_gen's tiles.parquet, or a generated flat grid.

Rows of the grid are difficulty levels (the curriculum moves envs between them), columns
are terrain types. Each tile has a spawn pose (x, y, z, yaw) and one or more goals (x, y, z).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

from shared.heightfield import Heightfield

REQUIRED_COLUMNS = ("row", "col", "type", "difficulty", "x_min", "x_max", "y_min", "y_max",
                    "spawn_x", "spawn_y", "spawn_z", "spawn_yaw", "goals")
"""Columns of tiles.parquet the env reads."""


@dataclass
class TileTable:
    """All tiles, as tensors indexed by tile id ``t`` (``[T]``) or by grid cell ``[row, col]``."""

    row: torch.Tensor
    """[T] long difficulty row."""
    col: torch.Tensor
    """[T] long type column."""
    type_names: tuple[str, ...]
    """Terrain type of each column id."""
    type_id: torch.Tensor
    """[T] long index into type_names."""
    difficulty: torch.Tensor
    """[T] float difficulty in [0, 1]."""
    bounds: torch.Tensor
    """[T, 4] float (x_min, x_max, y_min, y_max) of the tile."""
    spawn: torch.Tensor
    """[T, 4] float spawn (x, y, z, yaw); z is the terrain height at the spawn."""
    goals: torch.Tensor
    """[T, G, 3] float goals, padded by repeating the last one."""
    num_goals: torch.Tensor
    """[T] long number of real goals per tile."""
    grid: torch.Tensor
    """[rows, cols] long tile id of each grid cell (-1 where there is none)."""

    @property
    def num_rows(self) -> int:
        """Number of difficulty rows."""
        return int(self.grid.shape[0])

    @property
    def num_cols(self) -> int:
        """Number of type columns."""
        return int(self.grid.shape[1])

    def first_goals(self, k: int) -> TileTable:
        """The same tiles with each goal sequence cut to its first ``k`` goals (padding repeats the last kept)."""
        if k < 1:
            raise ValueError(f"goals: must be >= 1, got {k}")
        num = self.num_goals.clamp(max=k)
        index = torch.arange(self.goals.shape[1], device=num.device)[None, :].minimum(num[:, None] - 1)  # [T, G]
        goals = torch.gather(self.goals, 1, index[..., None].expand(-1, -1, 3))
        return TileTable(**{**vars(self), "goals": goals, "num_goals": num})

    def min_goal_path(self, radius: float) -> torch.Tensor:
        """[T] shortest walk (m) from the spawn to within ``radius`` of each goal in turn, for every tile."""
        points = torch.cat([self.spawn[:, None, :2], self.goals[:, :, :2]], dim=1)  # [T, 1 + G, 2]
        legs = (points[:, 1:] - points[:, :-1]).norm(dim=-1)  # [T, G]; padded goals add 0-length legs
        real = torch.arange(legs.shape[1], device=legs.device)[None, :] < self.num_goals[:, None]
        # the first leg starts at the spawn and ends on the radius; later legs may start and end on one
        slack = torch.full_like(legs, 2 * radius)
        slack[:, 0] = radius
        return ((legs - slack).clamp(min=0) * real).sum(-1)

    def to(self, device: torch.device | str) -> TileTable:
        """The same table on another device."""
        return TileTable(**{k: (v.to(device) if isinstance(v, torch.Tensor) else v) for k, v in vars(self).items()})


def _from_columns(row, col, types, difficulty, bounds, spawn, goal_lists, where: str) -> TileTable:
    n = len(row)
    if n == 0:
        raise ValueError(f"{where}: no tiles")
    names = tuple(sorted(set(types), key=list(types).index))
    type_id = np.array([names.index(t) for t in types])
    g = max(len(x) for x in goal_lists)
    if g == 0:
        raise ValueError(f"{where}: goals: every tile needs at least one goal")
    goals = np.zeros((n, g, 3))
    num = np.zeros(n, dtype=np.int64)
    for i, lst in enumerate(goal_lists):
        if not lst:
            raise ValueError(f"{where}: goals: tile (row {row[i]}, col {col[i]}) has no goal")
        arr = np.asarray(lst, dtype=np.float64).reshape(-1, 3)
        goals[i, : len(arr)] = arr
        goals[i, len(arr):] = arr[-1]
        num[i] = len(arr)
    grid = -np.ones((int(max(row)) + 1, int(max(col)) + 1), dtype=np.int64)
    for i, (r, c) in enumerate(zip(row, col, strict=True)):
        if grid[r, c] != -1:
            raise ValueError(f"{where}: two tiles at row {r}, col {c}")
        grid[r, c] = i
    f = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
    return TileTable(row=torch.as_tensor(np.asarray(row), dtype=torch.long),
                     col=torch.as_tensor(np.asarray(col), dtype=torch.long), type_names=names,
                     type_id=torch.as_tensor(type_id, dtype=torch.long), difficulty=f(difficulty),
                     bounds=f(bounds), spawn=f(spawn), goals=f(goals), num_goals=torch.as_tensor(num),
                     grid=torch.as_tensor(grid))


def load_tiles(path: str | Path) -> TileTable:
    """Read terrain_gen's tiles.parquet; a missing column raises naming the file and column."""
    path = Path(path)
    table = pq.read_table(path)
    missing = [c for c in REQUIRED_COLUMNS if c not in table.column_names]
    if missing:
        raise ValueError(f"{path}: missing column(s) {missing} (have {table.column_names})")
    d = table.select(list(REQUIRED_COLUMNS)).to_pydict()
    bounds = np.stack([d["x_min"], d["x_max"], d["y_min"], d["y_max"]], axis=1)
    spawn = np.stack([d["spawn_x"], d["spawn_y"], d["spawn_z"], d["spawn_yaw"]], axis=1)
    goal_lists = [[(g["x"], g["y"], g["z"]) for g in (lst or [])] for lst in d["goals"]]
    return _from_columns(d["row"], d["col"], d["type"], d["difficulty"], bounds, spawn, goal_lists, str(path))


def flat_grid(rows: int, cols: int, tile_size: float, resolution: float, goal_distance: float,
              ) -> tuple[Heightfield, TileTable]:
    """A flat ``rows x cols`` grid of tiles with a 1-tile border: spawn west of centre, goal east of it."""
    border = tile_size
    sx, sy = cols * tile_size + 2 * border, rows * tile_size + 2 * border
    nx, ny = int(round(sx / resolution)) + 1, int(round(sy / resolution)) + 1
    field = Heightfield(np.zeros((ny, nx), np.float32), resolution, (-border, -border))
    rr, cc = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    rr, cc = rr.reshape(-1), cc.reshape(-1)
    x0, y0 = cc * tile_size, rr * tile_size
    cx, cy = x0 + tile_size / 2, y0 + tile_size / 2
    bounds = np.stack([x0, x0 + tile_size, y0, y0 + tile_size], axis=1)
    spawn = np.stack([cx - goal_distance / 2, cy, np.zeros_like(cx), np.zeros_like(cx)], axis=1)
    goals = [[(x + goal_distance / 2, y, 0.0)] for x, y in zip(cx, cy, strict=True)]
    difficulty = rr / max(rows - 1, 1)
    types = [f"flat_{c}" for c in cc]
    return field, _from_columns(rr, cc, types, difficulty, bounds, spawn, goals, "flat grid")
