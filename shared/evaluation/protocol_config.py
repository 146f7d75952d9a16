"""The evaluation protocol's settings (cells, episodes, episode length, seed): a plain dataclass without
torch or the simulator, so stage configs holding one validate without importing the env."""

from __future__ import annotations

from dataclasses import dataclass

from shared.config import require


@dataclass
class Protocol:
    """Which cells, how many episodes, how long, which seed."""

    episodes: int = 8
    """Episodes per (type, row) cell."""
    types: tuple[str, ...] = ()
    """Terrain types to evaluate (empty: every type of the tile table)."""
    rows: tuple[int, ...] = ()
    """Difficulty rows to evaluate (empty: every row)."""
    episode_length_s: float = 20.0
    """Timeout (s) of an evaluation episode."""
    num_envs: int = 64
    """Envs stepped together (episodes of a wave)."""
    seed: int = 0
    """Seed of wave 0 (wave w uses seed + w)."""

    def __post_init__(self) -> None:
        require(self.episodes >= 1, "episodes", f"must be >= 1, got {self.episodes}")
        require(self.episode_length_s > 0, "episode_length_s", f"must be > 0, got {self.episode_length_s}")
        require(self.num_envs >= 1, "num_envs", f"must be >= 1, got {self.num_envs}")
        require(all(r >= 0 for r in self.rows), "rows", f"must be >= 0, got {list(self.rows)}")
