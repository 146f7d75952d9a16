"""Per-limb scaling of a human keypoint clip to G1 proportions.

Each limb segment (``keypoints.SEGMENTS``) keeps the human's direction and takes
the G1's length: the tree is rebuilt from the pelvis, ``child' = parent' + r_s
(child - parent)`` with ``r_s = L_G1 / median_t L_human``. The pelvis path itself
(and the terrain, so footholds stay on their treads) is scaled by the leg ratio
``(thigh_G1 + shank_G1) / (thigh_h + shank_h)``, so strides, stair rises and
walking speed shrink with the legs.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from stages.motion_retarget.keypoints import KP, SEGMENTS


@dataclass(frozen=True)
class Scaling:
    """The ratios used for one clip."""

    root: float
    """Leg ratio applied to the pelvis path and the terrain."""
    segments: dict[str, float]
    """``parent->child`` -> length ratio."""


@lru_cache(maxsize=1)
def g1_segment_lengths() -> dict[tuple[str, str], float]:
    """Segment lengths of the G1 keypoint sites in the default pose (m)."""
    from stages.motion_retarget.g1_sites import default_q, site_positions

    p = site_positions(default_q())
    return {(a, b): float(np.linalg.norm(p[KP[b]] - p[KP[a]])) for a, b in SEGMENTS}


def segment_lengths(positions: np.ndarray, present: np.ndarray) -> dict[tuple[str, str], float]:
    """Median length of each present segment of a [T, K, 3] clip."""
    out = {}
    for a, b in SEGMENTS:
        if present[KP[a]] and present[KP[b]]:
            out[(a, b)] = float(np.median(np.linalg.norm(positions[:, KP[b]] - positions[:, KP[a]], axis=-1)))
    return out


def scale_to_g1(positions: np.ndarray, present: np.ndarray) -> tuple[np.ndarray, Scaling]:
    """[T, K, 3] human keypoints -> G1-proportioned keypoints, and the ratios used."""
    g1 = g1_segment_lengths()
    human = segment_lengths(positions, present)
    for seg, length in human.items():
        if length < 1e-4:
            raise ValueError(f"segment {seg[0]} -> {seg[1]} has zero length: the profile maps two keypoints "
                             f"to the same joint")
    leg_h = sum(human[(f"{s}_hip", f"{s}_knee")] + human[(f"{s}_knee", f"{s}_ankle")] for s in ("left", "right"))
    leg_g = sum(g1[(f"{s}_hip", f"{s}_knee")] + g1[(f"{s}_knee", f"{s}_ankle")] for s in ("left", "right"))
    root = leg_g / leg_h
    out = np.full_like(positions, np.nan)
    out[:, KP["pelvis"]] = positions[:, KP["pelvis"]] * root
    ratios = {}
    for a, b in SEGMENTS:
        if (a, b) not in human:
            continue
        r = g1[(a, b)] / human[(a, b)]
        ratios[f"{a}->{b}"] = r
        out[:, KP[b]] = out[:, KP[a]] + r * (positions[:, KP[b]] - positions[:, KP[a]])
    return out, Scaling(root=root, segments=ratios)
