"""The AMP state s_t (paper Eq. 1) and its scaling: the one definition that
motion_retarget (reference clips) and train (policy rollouts, discriminator) share.

s_t = [projected gravity 3, joint positions 29, joint velocities 29,
       base linear velocity 3, base angular velocity 3]                 (67)

Scaling (FACTS §2): joint positions are relative to the default pose, joint
velocities are multiplied by ``JOINT_VEL_SCALE`` (0.05); gravity and base
velocities (expressed in the base frame) are left in SI units.
"""

from __future__ import annotations

from typing import Any

import numpy as np

NUM_JOINTS = 29
JOINT_VEL_SCALE = 0.05
"""Multiplier applied to joint velocities (rad/s) in s_t."""

LAYOUT: tuple[tuple[str, int], ...] = (
    ("projected_gravity", 3),
    ("joint_pos", NUM_JOINTS),
    ("joint_vel", NUM_JOINTS),
    ("base_lin_vel", 3),
    ("base_ang_vel", 3),
)
"""(name, width) of each slice of s_t, in order."""

AMP_DIM = sum(w for _, w in LAYOUT)
"""67."""


def _slices() -> dict[str, slice]:
    out, start = {}, 0
    for name, width in LAYOUT:
        out[name] = slice(start, start + width)
        start += width
    return out


SLICES: dict[str, slice] = _slices()
"""name -> slice of s_t."""


def _cat(parts: list[Any]) -> Any:
    if type(parts[0]).__module__.startswith("torch"):
        import torch

        return torch.cat(parts, dim=-1)
    return np.concatenate(parts, axis=-1)


def amp_state(projected_gravity: Any, joint_pos_rel: Any, joint_vel: Any, base_lin_vel: Any,
              base_ang_vel: Any) -> Any:
    """Assemble s_t [..., 67] from its parts (numpy or torch, batched on leading dims).

    ``joint_pos_rel`` is joint position minus the default pose; ``joint_vel`` is in rad/s
    (scaled here); base velocities are in the base frame.
    """
    return _cat([projected_gravity, joint_pos_rel, joint_vel * JOINT_VEL_SCALE, base_lin_vel, base_ang_vel])


def split(state: Any) -> dict[str, Any]:
    """Inverse of ``amp_state``: name -> [..., width] views (joint_vel left scaled)."""
    if state.shape[-1] != AMP_DIM:
        raise ValueError(f"AMP state: expected last dim {AMP_DIM}, got {tuple(state.shape)}")
    return {name: state[..., s] for name, s in SLICES.items()}


def layout_metadata() -> str:
    """Human-readable layout string stored in artifact metadata."""
    return ", ".join(f"{n}[{s.start}:{s.stop}]" for n, s in SLICES.items()) + f"; joint_vel x{JOINT_VEL_SCALE}"
