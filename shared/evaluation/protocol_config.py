"""The evaluation protocol's settings (cells, episodes, episode length, seed): a plain dataclass without
torch or the simulator, so stage configs holding one validate without importing the env."""

from __future__ import annotations

from dataclasses import dataclass, field

from shared.config import require
from shared.sim.config import TerminationConfig

JUDGED_FALLS: dict[str, float] = {"max_tilt": TerminationConfig.max_tilt,
                                  "min_base_height": TerminationConfig.min_base_height}
"""The falls every policy is judged by (the env's default terminations, FACTS §5), whatever its training
env ended episodes at: a config that trains with stricter ones (lost episodes end sooner) is not scored
on them, so its figures compare with everyone else's."""


@dataclass
class Protocol:
    """Which cells, how many episodes, how long, which seed."""

    episodes: int = 8
    """Episodes per (type, row) cell."""
    type_episodes: dict[str, int] = field(default_factory=dict)
    """Episodes per cell of the named types, in place of ``episodes`` (more where a comparison reads)."""
    types: tuple[str, ...] = ()
    """Terrain types to evaluate (empty: every type of the tile table)."""
    rows: tuple[int, ...] = ()
    """Difficulty rows to evaluate (empty: every row)."""
    episode_length_s: float = 20.0
    """Timeout (s) of an evaluation episode."""
    num_envs: int = 64
    """Env slots stepped together; the episodes stream through them (a slot that ends starts the next)."""
    seed: int = 0
    """Seed of the rollout's env and depth-noise generators (seeded once, at its start)."""
    goals: int = 1
    """Goals of the tile's sequence an episode must reach for success (a tile with fewer needs all of its own).
    1 is a traversal: from the spawn across the tile's feature to the goal ahead (3.775 m on the 8 m tiles).
    The whole 4-goal loop of an 8 m tile is at least 17.0 m, 21.2 s at the top commanded 0.8 m/s: the
    harness warns (``UnreachableGoalWarning``) when no policy could reach the count in ``episode_length_s``."""

    def __post_init__(self) -> None:
        require(self.episodes >= 1, "episodes", f"must be >= 1, got {self.episodes}")
        bad = {t: k for t, k in self.type_episodes.items() if not isinstance(k, int) or k < 1}
        require(not bad, "type_episodes", f"counts must be integers >= 1, got {bad}")
        require(self.episode_length_s > 0, "episode_length_s", f"must be > 0, got {self.episode_length_s}")
        require(self.goals >= 1, "goals", f"must be >= 1, got {self.goals}")
        require(self.num_envs >= 1, "num_envs", f"must be >= 1, got {self.num_envs}")
        require(all(r >= 0 for r in self.rows), "rows", f"must be >= 0, got {list(self.rows)}")
