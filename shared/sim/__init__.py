"""The batched G1 parkour env (rsl-rl-lib VecEnv) that train, distill_eval and deploy's sim-to-sim gate
share; see env.py."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from shared.sim.config import EnvConfig

if TYPE_CHECKING:
    from shared.sim.env import ParkourEnv

__all__ = ["EnvConfig", "ParkourEnv"]


def __getattr__(name: str) -> Any:
    # ParkourEnv pulls MuJoCo, numba and torch: imported on first use, so reading the env's config
    # (pipeline.yaml validation) stays light
    if name == "ParkourEnv":
        from shared.sim.env import ParkourEnv

        return ParkourEnv
    raise AttributeError(f"module 'shared.sim' has no attribute {name!r}")
