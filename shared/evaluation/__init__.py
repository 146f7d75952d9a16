"""Policy evaluation on the shared env: the per-terrain protocol, depth-noise settings, policy loaders.

distill_eval builds its tables and plots on it; train can reuse it for its own evaluation.json.
The settings (``Protocol``, noise) import light; the protocol's env side (``make_eval_env``,
``rollout``, ...) pulls the simulator and torch and is imported on first use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from shared.evaluation.noise import CORRUPTIONS, NoiseSetting, parse_setting
from shared.evaluation.protocol_config import Protocol

if TYPE_CHECKING:
    from shared.evaluation.protocol import (
        CAUSES,
        Cell,
        EvalRun,
        episode_jobs,
        grid_cells,
        make_eval_env,
        rollout,
    )

_ENV_SIDE = ("CAUSES", "Cell", "EvalRun", "episode_jobs", "grid_cells", "make_eval_env", "rollout")

__all__ = ["CAUSES", "CORRUPTIONS", "Cell", "EvalRun", "NoiseSetting", "Protocol", "episode_jobs", "grid_cells",
           "make_eval_env", "parse_setting", "rollout"]


def __getattr__(name: str) -> Any:
    if name in _ENV_SIDE:
        from shared.evaluation import protocol

        return getattr(protocol, name)
    raise AttributeError(f"module 'shared.evaluation' has no attribute {name!r}")
