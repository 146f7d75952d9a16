"""A later training phase: new reward weights from a given iteration (``PhaseConfig``)."""

from __future__ import annotations

from shared.sim.env import ParkourEnv
from stages.train.config import PhaseConfig


class Phase:
    """One of JointPPO's ``iteration_hooks``: gives the training env the phase's reward weights, once, before the rollout
    of the phase's first iteration (at once when a resume starts past it)."""

    def __init__(self, env: ParkourEnv, cfg: PhaseConfig):
        self.env, self.cfg = env, cfg
        self.active = False
        """Whether the phase has begun."""

    def __call__(self, iteration: int) -> None:
        if self.active or not self.cfg.enabled or iteration < self.cfg.start_iteration:
            return
        self.env.set_reward_weights(self.cfg.rewards)
        self.active = True
        print(f"train: phase from iteration {iteration}: "
              + ", ".join(f"{k} {v:g}" for k, v in self.cfg.rewards.items()), flush=True)
