"""One builder per FACTS §4 family; ``build_tile`` picks it from the terrain type."""

from __future__ import annotations

import numpy as np

from ..config import ASCENDING, FAMILY, TerrainGenConfig
from ..grid import GridLayout
from .base import Box, TileBuild
from .boxes import build_boxes
from .gaps import build_gaps
from .pyramid import build_slope, build_steps
from .rough import build_rough


def feature_cells(cfg: TerrainGenConfig) -> int:
    """Half-side, in cells, of the square inside the goal ring where features may go."""
    return int(np.floor(cfg.feature_half / cfg.resolution + 1e-6))


def build_tile(cfg: TerrainGenConfig, terrain_type: str, d: float, layout: GridLayout,
               rng: np.random.Generator) -> TileBuild:
    """Bake one tile of ``terrain_type`` at difficulty ``d``."""
    family = FAMILY[terrain_type]
    fc = feature_cells(cfg)
    if family in ("stairs", "platforms"):
        return build_steps(getattr(cfg, family), ASCENDING[terrain_type], d, layout, fc)
    if family == "slope":
        return build_slope(cfg.slope, d, layout, fc)
    if family == "gaps":
        return build_gaps(cfg.gaps, d, layout, fc)
    if family == "rough":
        return build_rough(cfg.rough, d, layout, fc, rng)
    if family in ("boxes", "obstacles"):
        return build_boxes(getattr(cfg, family), d, layout, fc, rng)
    raise KeyError(f"terrain type {terrain_type!r} has no builder (family {family!r})")


__all__ = ["Box", "TileBuild", "build_tile", "feature_cells"]
