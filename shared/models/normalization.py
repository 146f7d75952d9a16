"""The policy's running observation normaliser, with a per-feature floor on the std it divides by."""

from __future__ import annotations

import torch
from rsl_rl.modules import EmpiricalNormalization


class FlooredNormalization(EmpiricalNormalization):
    """rsl-rl's EmpiricalNormalization, dividing by max(std, floor) instead of std + 0.01.

    With std + 0.01, a feature that never varied in training (the lateral command, held at 0)
    is multiplied by ~100 the first time it moves on the robot. The floor (``shared.policy_obs
    .NORM_FLOOR``) bounds that gain at a physically meaningful scale per feature.
    """

    def __init__(self, floor: list[float] | torch.Tensor) -> None:
        """``floor`` [D] per feature (the normalised feature count is its length)."""
        floor = torch.as_tensor(floor, dtype=torch.float32)
        if floor.ndim != 1 or not bool((floor > 0).all()):
            raise ValueError(f"FlooredNormalization: floor must be a 1-D positive vector, got {tuple(floor.shape)}")
        super().__init__(int(floor.numel()))
        self.register_buffer("floor", floor.unsqueeze(0))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(x - mean) / max(std, floor)."""
        return (x - self._mean) / torch.maximum(self._std, self.floor)
