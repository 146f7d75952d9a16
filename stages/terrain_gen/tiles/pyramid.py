"""Square pyramids around the spawn platform: stairs, high platforms and the slope.

Descending types put the platform on top (heights > 0); ascending ones sink it
(heights < 0), so every tile meets its neighbours on flat ground at height 0.
"""

from __future__ import annotations

import numpy as np

from ..config import SlopeConfig, StairsConfig
from ..grid import GridLayout
from .base import TileBuild, cells, lerp, metres


def build_steps(sec: StairsConfig, ascend: bool, d: float, layout: GridLayout, feature_cells: int) -> TileBuild:
    """Stairs or high platforms: equal risers every ``tread`` from the platform edge out to the goal ring."""
    res = layout.resolution
    p_c = cells(sec.platform / 2, res)
    t_c = cells(sec.tread, res)
    num_steps = (feature_cells - p_c) // t_c + 1  # risers; the last one still lies inside the feature square
    riser = lerp(sec.riser, d)
    ring = layout.ring  # [n, n]
    crossed = np.where(ring < p_c, 0, np.minimum((ring - p_c) // t_c + 1, num_steps))
    sign = -1.0 if ascend else 1.0
    heights = sign * (num_steps - crossed) * riser
    return TileBuild(heights=heights.astype(np.float64), feature="riser_height", params={
        "riser_height": riser,
        "tread": metres(t_c, res),
        "num_steps": int(num_steps),
        "platform_width": metres(2 * p_c, res),
        "platform_height": sign * num_steps * riser,
    })


def build_slope(sec: SlopeConfig, d: float, layout: GridLayout, feature_cells: int) -> TileBuild:
    """Climb Slope: an inverted pyramid whose faces rise at ``slope`` from the platform to the goal ring."""
    res = layout.resolution
    p = metres(cells(sec.platform / 2, res), res)
    fh = metres(feature_cells, res)
    slope = lerp(sec.slope, d)
    a = np.abs(layout.local_axis)
    cheb = np.maximum(a[None, :], a[:, None])  # [n, n] continuous ring radius (m)
    heights = -slope * (fh - np.clip(cheb, p, fh))
    return TileBuild(heights=heights, feature="slope", params={
        "slope": slope,
        "slope_deg": float(np.degrees(np.arctan(slope))),
        "platform_width": round(2 * p, 9),
        "platform_height": -slope * (fh - p),
        "ramp_length": round(fh - p, 9),
    })
