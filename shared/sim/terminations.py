"""Termination terms (FACTS §5): each returns [N] bool; timeouts are reported apart."""

from __future__ import annotations

import torch


def torso_contact(force: torch.Tensor, threshold: float) -> torch.Tensor:
    """Any of the given bodies [N, B] (torso, pelvis) touches the terrain."""
    return (force > threshold).any(-1)


def bad_orientation(projected_gravity: torch.Tensor, max_tilt: float) -> torch.Tensor:
    """The base tilts more than ``max_tilt`` rad from upright."""
    return torch.acos((-projected_gravity[:, 2]).clamp(-1.0, 1.0)) > max_tilt


def base_too_low(base_z: torch.Tensor, terrain_z: torch.Tensor, min_height: float) -> torch.Tensor:
    """The pelvis is lower than ``min_height`` above the terrain under it."""
    return (base_z - terrain_z) < min_height


def joint_out_of_range(q: torch.Tensor, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """Any joint reading [N, J] lies outside [low, high] (the deploy runtime's joint-limit trip)."""
    return ((q < low) | (q > high)).any(-1)


def out_of_bounds(inside: torch.Tensor) -> torch.Tensor:
    """The base left the terrain (``inside`` [N] from ``HeightMap.inside``)."""
    return ~inside


def timeout(episode_length: torch.Tensor, max_episode_length: int) -> torch.Tensor:
    """The episode reached its maximum length (a time limit, not a failure)."""
    return episode_length >= max_episode_length
