"""Terrain curriculum: moves each env between difficulty rows of its type column at reset.

Rule (legged_gym / mjlab, FACTS §4), applied when an episode ends:
- promote (row + 1) if the robot reached its final goal, or walked farther than
  ``promote_fraction`` x tile size from its spawn;
- otherwise demote (row - 1) if it walked less than ``demote_fraction`` x the distance its
  commands asked for (integral of |v_cmd| over the episode);
- a robot promoted past the last row goes to a random row (so no row is forgotten);
  rows never go below 0. Standing episodes leave the row unchanged.
"""

from __future__ import annotations

import torch


def update_levels(level: torch.Tensor, walked: torch.Tensor, commanded: torch.Tensor, success: torch.Tensor,
                  standing: torch.Tensor, tile_size: float, promote_fraction: float, demote_fraction: float,
                  num_rows: int, generator: torch.Generator) -> torch.Tensor:
    """New row [n] for envs ending an episode, from their row, walked and commanded distances (m)."""
    promote = success | (walked > promote_fraction * tile_size)
    demote = ~promote & (walked < demote_fraction * commanded)
    new = level + promote.long() - demote.long()
    new = torch.where(standing, level, new)
    wrapped = torch.randint(0, num_rows, level.shape, generator=generator, device=level.device)
    new = torch.where(new >= num_rows, wrapped, new)
    return new.clamp(min=0)
