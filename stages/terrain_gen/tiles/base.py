"""What every tile builder returns, and the small helpers they share."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Box:
    """An axis-aligned box in tile cells: rows ``j0:j1``, columns ``i0:i1``."""

    i0: int
    """First cell column (x)."""
    i1: int
    """One past the last cell column."""
    j0: int
    """First cell row (y)."""
    j1: int
    """One past the last cell row."""
    height: float
    """Top height above the ground (m)."""


@dataclass
class TileBuild:
    """One baked tile, in tile-local cells."""

    heights: np.ndarray
    """float64 [n, n] heights (m), row = y, column = x."""
    feature: str
    """Name of the headline feature size (e.g. "riser_height"), for success-per-size reports."""
    params: dict[str, float | int] = field(default_factory=dict)
    """Feature parameters as built (snapped to cells), including ``feature``'s value."""
    boxes: list[Box] = field(default_factory=list)
    """Boxes of box-type tiles."""

    @property
    def feature_value(self) -> float:
        """Value of the headline feature."""
        return float(self.params[self.feature])


def lerp(rng: tuple[float, float], d: float) -> float:
    """min + d * (max - min)."""
    return round(rng[0] + d * (rng[1] - rng[0]), 12)  # 12 digits: 0.23, not 0.22999999999999998


def cells(length: float, resolution: float, minimum: int = 1) -> int:
    """A length in whole cells (at least ``minimum``)."""
    return max(minimum, int(round(length / resolution)))


def metres(num_cells: int, resolution: float) -> float:
    """A whole number of cells in metres, rounded so 7 * 0.05 reads 0.35."""
    return round(num_cells * resolution, 9)
