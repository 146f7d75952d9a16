"""The batched G1 parkour env for training (rsl-rl-lib VecEnv); see env.py."""

from stages.train.env.config import EnvConfig
from stages.train.env.env import ParkourEnv

__all__ = ["EnvConfig", "ParkourEnv"]
