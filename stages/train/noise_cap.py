"""The action std by training iteration: a bound (``model.max_noise_std``) or a schedule (``model.noise_std_schedule``).

rsl-rl's ``GaussianDistribution`` clamps its std parameter into ``std_range`` on every forward pass, so a
parameter above the bound gets no gradient and never comes back: started at the cap (R1:
``init_noise_std`` = ``max_noise_std`` = 0.5), the std sat at 0.508-0.516 on every joint from iteration
100 to 1599 (train README, "The action std"). Here:

- a bound alone is a projection: after every update the parameter is clamped in place, so it stays
  learnable under the bound;
- a schedule sets the std (both ends of ``std_range``, so no gradient moves it): R1 walked with its std
  held at 0.5, and lowering it once a walk is learned helps, while a std learned from the start fell
  early and settled on a shuffle (train README).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn


class NoiseCap:
    """JointPPO's iteration hook: the std of the next rollout, bounded (projected) or scheduled (set)."""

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
        if self.points:  # scheduled: the std is b
            d.std_range[0] = b
            d.log_std_range[0] = math.log(b)
        with torch.no_grad():
            if d.std_type == "scalar":
                d.std_param.clamp_(d.std_range[0], b)
            else:
                d.log_std_param.clamp_(d.log_std_range[0], math.log(b))
