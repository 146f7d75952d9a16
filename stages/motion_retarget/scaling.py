"""Scaling a human keypoint clip to G1 proportions.

Two kinds of segment (``keypoints.SEGMENTS``):

- **Limbs** (thigh, shank, foot, upper arm, forearm, hand; pelvis -> chest through the
  waist joints) keep the human's direction and take the G1's length: ``child' =
  parent' + r_s (child - parent)`` with ``r_s = L_G1 / median_t L_human``.
- **Rigid offsets** (pelvis -> hips, chest -> shoulders and head) are not limbs: no G1
  joint changes them, so copying a human direction cannot be matched. Real skeletons
  make this matter: a CMU root sits ~10 cm above the hip centre with the hip joints
  below and ahead of it, and a human's hips are ~14 cm apart against the G1's 23 cm.
  These points are placed with the G1's own offset, expressed in the human body frame
  of that segment (``frames.pelvis_frame`` / ``torso_frame``, the frames the IK's derived
  orientation targets come from), so pelvis, hips, chest and shoulders stay one rigid,
  reachable body whatever the source's rest pose.

The human pelvis keypoint is replaced by the hip centre (the G1 pelvis site is the hip
centre): a BVH root joint rarely is one. The pelvis path (and the terrain, so footholds
stay on their treads) is scaled by the leg ratio ``(thigh_G1 + shank_G1) / (thigh_h +
shank_h)``, so strides, stair rises and walking speed shrink with the legs.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from stages.motion_retarget.frames import pelvis_frame, torso_frame
from stages.motion_retarget.keypoints import KP, SEGMENTS

RIGID_SEGMENTS: dict[tuple[str, str], str] = {
    ("pelvis", "left_hip"): "pelvis", ("pelvis", "right_hip"): "pelvis",
    ("torso", "head"): "torso", ("torso", "left_shoulder"): "torso", ("torso", "right_shoulder"): "torso",
}
"""Segments placed by the G1 offset in a body frame (value: which frame), not by the human direction."""


@dataclass(frozen=True)
class Scaling:
    """The ratios used for one clip."""

    root: float
    """Leg ratio applied to the pelvis path and the terrain."""
    segments: dict[str, float]
    """``parent->child`` -> length ratio of the limb segments (rigid ones take the G1 offset)."""


@lru_cache(maxsize=1)
def _g1_default_sites() -> np.ndarray:
    from stages.motion_retarget.g1_sites import default_q, site_positions

    return site_positions(default_q())[None]


@lru_cache(maxsize=1)
def g1_segment_lengths() -> dict[tuple[str, str], float]:
    """Segment lengths of the G1 keypoint sites in the default pose (m)."""
    p = _g1_default_sites()[0]
    return {(a, b): float(np.linalg.norm(p[KP[b]] - p[KP[a]])) for a, b in SEGMENTS}


@lru_cache(maxsize=1)
def g1_rigid_offsets() -> dict[tuple[str, str], np.ndarray]:
    """Rigid segment -> the child's G1 offset from its parent, in that segment's keypoint frame (m)."""
    p = _g1_default_sites()
    frames = {"pelvis": pelvis_frame(p)[0], "torso": torso_frame(p)[0]}
    return {(a, b): frames[f].T @ (p[0, KP[b]] - p[0, KP[a]]) for (a, b), f in RIGID_SEGMENTS.items()}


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
    rigid = g1_rigid_offsets()
    human_in = positions
    positions = positions.copy()
    positions[:, KP["pelvis"]] = 0.5 * (positions[:, KP["left_hip"]] + positions[:, KP["right_hip"]])
    human = segment_lengths(positions, present)
    for seg, length in human.items():
        if length < 1e-4 and seg not in rigid:
            raise ValueError(f"segment {seg[0]} -> {seg[1]} has zero length: the profile maps two keypoints "
                             f"to the same joint")
    for a, b in (("left_hip", "right_hip"), ("left_shoulder", "right_shoulder")):
        if np.median(np.linalg.norm(human_in[:, KP[a]] - human_in[:, KP[b]], axis=-1)) < 1e-3:
            raise ValueError(f"keypoints {a} and {b} coincide: the profile maps both sides to one joint")
    leg_h = sum(human[(f"{s}_hip", f"{s}_knee")] + human[(f"{s}_knee", f"{s}_ankle")] for s in ("left", "right"))
    leg_g = sum(g1[(f"{s}_hip", f"{s}_knee")] + g1[(f"{s}_knee", f"{s}_ankle")] for s in ("left", "right"))
    root = leg_g / leg_h
    out = np.full_like(positions, np.nan)
    out[:, KP["pelvis"]] = positions[:, KP["pelvis"]] * root
    frames = {"pelvis": pelvis_frame(positions)}
    ratios = {}
    for a, b in SEGMENTS:
        if (a, b) not in human:
            continue
        if (a, b) in rigid:
            if RIGID_SEGMENTS[(a, b)] not in frames:  # torso frame: after the chest is placed
                frames["torso"] = torso_frame(positions)
            out[:, KP[b]] = out[:, KP[a]] + frames[RIGID_SEGMENTS[(a, b)]] @ rigid[(a, b)]
            continue
        r = g1[(a, b)] / human[(a, b)]
        ratios[f"{a}->{b}"] = r
        out[:, KP[b]] = out[:, KP[a]] + r * (positions[:, KP[b]] - positions[:, KP[a]])
    return out, Scaling(root=root, segments=ratios)
