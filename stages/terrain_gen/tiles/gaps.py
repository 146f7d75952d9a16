"""Gaps Crossing: concentric square pits separated by landing rings."""

from __future__ import annotations

import numpy as np

from ..config import GapsConfig
from ..grid import GridLayout
from .base import TileBuild, cells, lerp, metres


def build_gaps(sec: GapsConfig, d: float, layout: GridLayout, feature_cells: int) -> TileBuild:
    """Pits of ``width`` x ``depth`` from the platform edge outward, as many as fit inside the goal ring."""
    res = layout.resolution
    p_c = cells(sec.platform / 2, res)
    g_c = cells(lerp(sec.width, d), res)
    l_c = cells(sec.landing, res)
    depth = lerp(sec.depth, d)
    starts = np.arange(p_c, feature_cells - g_c + 1, g_c + l_c)  # first ring of each pit
    ring = layout.ring  # [n, n]
    offset = ring - p_c
    in_pit = (offset >= 0) & (offset % (g_c + l_c) < g_c) & (ring < (starts[-1] + g_c))
    heights = np.where(in_pit, -depth, 0.0)
    return TileBuild(heights=heights, feature="gap_width", params={
        "gap_width": metres(g_c, res),
        "gap_depth": depth,
        "num_gaps": int(len(starts)),
        "landing_width": metres(l_c, res),
        "platform_width": metres(2 * p_c, res),
        "platform_height": 0.0,
    })
