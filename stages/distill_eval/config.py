"""Typed params of the distill_eval stage (part 1: per-terrain evaluation and depth-noise sweeps)."""

from __future__ import annotations

from dataclasses import dataclass, field

from shared.config import require
from shared.evaluation import Protocol, parse_setting


@dataclass
class PolicySpec:
    """One policy to evaluate: a train checkpoint (.pt), a checkpoint folder (its newest) or an ONNX export."""

    path: str = "artifacts/train/parkourformer/checkpoints"
    """Repo-relative path; the run's train_cfg.json must sit next to it or one folder up."""
    name: str = ""
    """Row name in the tables (empty: the actor name from train_cfg.json)."""
    ablation: bool = False
    """Listed in Table 3 (ablations) instead of Table 1."""
    optional: bool = False
    """Skip the row, with a log line, when its path is absent (an ``optional_deps`` path in pipeline.yaml);
    a row that is not optional and whose path is absent is an error naming the path."""

    def __post_init__(self) -> None:
        require(bool(self.path), "path", "must name a .pt, .onnx or checkpoint folder")


@dataclass
class DistillEvalConfig:
    """The distill_eval stage."""

    policies: tuple[PolicySpec, ...] = (PolicySpec(),)
    """Policies to compare (one table row each)."""
    protocol: Protocol = field(default_factory=Protocol)
    """Cells, episodes per cell, episode length, seed."""
    noise: tuple[str, ...] = ("clean", "train")
    """Depth-noise settings: clean, train, <corruption>:<strength> (shared/evaluation/noise.py)."""
    table_noise: str = "train"
    """The setting Tables 1-3 and the heatmap report (one of ``noise``)."""
    record_episodes: int = 1
    """Episodes per terrain type written to rollouts.mcap (first policy, ``table_noise``)."""
    record_s: float = 6.0
    """Length (s) of each recorded episode."""
    video: bool = True
    """Render rollouts.mp4 of the recorded episodes where an offscreen GL backend exists."""
    nthread: int = 0
    """Threads of the physics batch and depth kernels (0 = all cores)."""

    def __post_init__(self) -> None:
        require(len(self.policies) >= 1, "policies", "list at least one policy")
        names = [p.name for p in self.policies if p.name]
        require(len(names) == len(set(names)), "policies", f"names must be unique, got {names}")
        require(len(self.noise) >= 1 and len(set(self.noise)) == len(self.noise), "noise",
                f"must list each setting once, got {list(self.noise)}")
        for s in self.noise:
            try:
                parse_setting(s)
            except ValueError as exc:
                require(False, "noise", str(exc))
        require(self.table_noise in self.noise, "table_noise", f"{self.table_noise!r} is not in noise {list(self.noise)}")
        require(self.record_episodes >= 0, "record_episodes", "must be >= 0")
        require(self.record_s > 0, "record_s", "must be > 0")
        require(self.nthread >= 0, "nthread", "must be >= 0")


PAPER_LABELS: dict[str, str] = {
    "mlp": "1-MLP(w/o MoE)",
    "moe": "4-MLP(MoE)",
    "transformer": "Vanilla Transformer",
    "parkourformer": "Ours(ParkourFormer)",
    "no_mse": "w/o supervise signal(MSE)",
    "no_rgbd": "w/o RGB-D Query",
    "no_rgbd_query": "w/o RGB-D in the query only",
    "no_future": "w/o future prediction",
}
"""Row labels of the paper's tables per train instance (others are labelled by their key)."""


@dataclass
class CompareConfig:
    """The tables stage: every train instance evaluated on one protocol, Tables 1-3 and the dynamics figure."""

    table1: tuple[str, ...] = ("mlp", "moe", "transformer", "parkourformer")
    """Train instances of Tables 1 and 2, in row order."""
    table3: tuple[str, ...] = ("parkourformer", "no_mse", "no_rgbd", "no_rgbd_query", "no_future")
    """Train instances of Table 3 (the full model first), in row order."""
    labels: dict[str, str] = field(default_factory=lambda: dict(PAPER_LABELS))
    """Row label per instance."""
    protocol: Protocol = field(default_factory=Protocol)
    """Cells, episodes per cell, episode length, seed: the same for every instance."""
    noise: str = "train"
    """Depth-noise setting the tables are measured under (shared/evaluation/noise.py)."""
    dynamics: tuple[str, ...] = ("reward/track_lin_vel", "metrics/tracking_vel", "Loss/surrogate", "Loss/value")
    """metrics.parquet columns of the training-dynamics figure, one panel each."""
    nthread: int = 0
    """Threads of the physics batch and depth kernels (0 = all cores)."""

    def __post_init__(self) -> None:
        for key in ("table1", "table3"):
            rows = getattr(self, key)
            require(len(rows) >= 1 and len(set(rows)) == len(rows), key, f"must list each instance once, got {list(rows)}")
        try:
            parse_setting(self.noise)
        except ValueError as exc:
            require(False, "noise", str(exc))
        require(len(self.dynamics) >= 1, "dynamics", "list at least one metrics column")
        require(self.nthread >= 0, "nthread", "must be >= 0")
