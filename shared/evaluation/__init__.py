"""Policy evaluation on the shared env: the per-terrain protocol, depth-noise settings, policy loaders.

distill_eval builds its tables and plots on it; train can reuse it for its own evaluation.json.
"""

from shared.evaluation.noise import CORRUPTIONS, NoiseSetting, parse_setting
from shared.evaluation.protocol import CAUSES, Cell, EvalRun, Protocol, grid_cells, make_eval_env, rollout

__all__ = ["CAUSES", "CORRUPTIONS", "Cell", "EvalRun", "NoiseSetting", "Protocol", "grid_cells", "make_eval_env",
           "parse_setting", "rollout"]
