"""The batched G1 parkour env (rsl-rl-lib VecEnv) that train, distill_eval and deploy's sim-to-sim gate
share; see env.py."""

from shared.sim.config import EnvConfig
from shared.sim.env import ParkourEnv

__all__ = ["EnvConfig", "ParkourEnv"]
