"""The action std's upper bound, by training iteration (``model.max_noise_std``, ``model.noise_std_schedule``).

rsl-rl's ``GaussianDistribution`` clamps its std parameter into ``std_range`` on every forward pass, so a
parameter above the bound gets no gradient and never comes back: started at the cap (R1:
``init_noise_std`` = ``max_noise_std`` = 0.5), the std sat at 0.508-0.516 on every joint from iteration
100 to 1599 (train README, "The action std"). Here the bound is a projection instead: after every update
the parameter is clamped in place, so it stays learnable under the bound, and a schedule can lower the
bound once the balance is learned, when the noise ends more of the episodes than it explores.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn


class NoiseCap:
    """JointPPO's iteration hook: sets the std bound of the next rollout and projects the std parameter under it."""

    def __init__(self, distribution: nn.Module, max_std: float | None,
                 schedule: tuple[tuple[int, float], ...] | None):
        if not hasattr(distribution, "std_range"):
            raise TypeError(f"model.noise_std_schedule: the actor's {type(distribution).__name__} has no std to bound")
        if max_std is None and not schedule:
            raise ValueError("NoiseCap: neither max_std nor a schedule bounds the std")
        self.distribution, self.max_std = distribution, max_std
        self.points = tuple((int(i), float(s)) for i, s in schedule) if schedule else ()

    def bound(self, iteration: int) -> float:
        """The std bound at ``iteration``: the schedule's piecewise-linear value (held beyond its ends), at most max_std."""
        b = math.inf if self.max_std is None else float(self.max_std)
        if self.points:
            its, stds = zip(*self.points, strict=True)
            b = min(b, float(np.interp(iteration, its, stds)))
        return b

    def __call__(self, iteration: int) -> None:
        b = self.bound(iteration)
        d = self.distribution
        d.std_range[1] = b
        d.log_std_range[1] = math.log(b)
        with torch.no_grad():
            if d.std_type == "scalar":
                d.std_param.clamp_(max=b)
            else:
                d.log_std_param.clamp_(max=math.log(b))
