"""Boxes and Walk Over Obstacles: non-overlapping boxes scattered around the spawn platform."""

from __future__ import annotations

import numpy as np

from ..config import BoxesConfig
from ..grid import GridLayout
from .base import Box, TileBuild, cells, lerp, metres

_TRIES_PER_BOX = 100
"""Random candidates drawn per wanted box before giving up on a full tile."""


def place_boxes(sec: BoxesConfig, layout: GridLayout, feature_cells: int, rng: np.random.Generator) -> list[tuple[int, int, int, int]]:
    """Up to ``sec.count`` boxes (i0, i1, j0, j1) in tile cells, ``clearance`` apart, off the platform."""
    res = layout.resolution
    n = layout.tile_cells
    lo, hi = n // 2 - feature_cells, n // 2 + feature_cells  # boxes stay inside the goal ring
    p_c = cells(sec.platform / 2, res)
    c_c = cells(sec.clearance, res)
    blocked = np.zeros((n, n), dtype=bool)
    blocked[n // 2 - p_c:n // 2 + p_c, n // 2 - p_c:n // 2 + p_c] = True
    tries = sec.count * _TRIES_PER_BOX
    smin, smax = cells(sec.size[0], res), cells(sec.size[1], res)
    sizes = rng.integers(smin, smax + 1, size=(tries, 2))  # [tries, (w, l)] in cells
    corner = rng.random((tries, 2))  # [tries, (x, y)] fraction of the free range
    placed: list[tuple[int, int, int, int]] = []
    for (w, h), (fx, fy) in zip(sizes.tolist(), corner.tolist(), strict=True):
        i0 = lo + int(fx * (hi - lo - w + 1))
        j0 = lo + int(fy * (hi - lo - h + 1))
        if blocked[j0:j0 + h, i0:i0 + w].any():
            continue
        placed.append((i0, i0 + w, j0, j0 + h))
        blocked[max(j0 - c_c, 0):j0 + h + c_c, max(i0 - c_c, 0):i0 + w + c_c] = True
        if len(placed) == sec.count:
            break
    return placed


def build_boxes(sec: BoxesConfig, d: float, layout: GridLayout, feature_cells: int,
                rng: np.random.Generator) -> TileBuild:
    """Boxes of height ``lerp(height, d)`` on flat ground."""
    res = layout.resolution
    height = lerp(sec.height, d)
    heights = np.zeros((layout.tile_cells, layout.tile_cells))
    boxes = [Box(i0, i1, j0, j1, height) for i0, i1, j0, j1 in place_boxes(sec, layout, feature_cells, rng)]
    for b in boxes:
        heights[b.j0:b.j1, b.i0:b.i1] = b.height
    sides = [b.i1 - b.i0 for b in boxes] + [b.j1 - b.j0 for b in boxes]  # cells
    return TileBuild(heights=heights, feature="box_height", boxes=boxes, params={
        "box_height": height,
        "num_boxes": len(boxes),
        "box_size_min": metres(min(sides), res) if boxes else 0.0,
        "box_size_max": metres(max(sides), res) if boxes else 0.0,
        "box_clearance": metres(cells(sec.clearance, res), res),
        "platform_width": metres(2 * cells(sec.platform / 2, res), res),
        "platform_height": 0.0,
    })
