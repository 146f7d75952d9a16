"""Episode metrics per terrain type and difficulty row (FACTS §5, paper Table 2).

- success: the final goal was reached (within the goal radius) before the timeout, with no termination;
- target-near ratio: share of the episode's steps spent within the goal radius of the current goal;
- tracking-velocity score: mean over the episode of exp(-|v_cmd_xy - v_xy|^2 / std^2);
- distance: path length (m) of the base in the xy plane;
- single_stance: share of the episode's steps with exactly one foot on the ground. A walking gait
  spends most of its time there (~0.6-0.8: each foot swings ~40% of a cycle); a robot that stands, shuffles or lunges forward on both feet ~0.
"""

from __future__ import annotations

import torch

METRICS = ("success", "target_near_ratio", "tracking_vel", "distance", "single_stance")
"""Names of the per-episode metrics."""


class EpisodeMetrics:
    """Running per-env sums during episodes, and totals per (type column, row) over finished ones."""

    def __init__(self, num_envs: int, num_cols: int, num_rows: int, device: torch.device | str):
        self.near_steps = torch.zeros(num_envs, device=device)
        """[N] steps within the goal radius so far."""
        self.track_sum = torch.zeros(num_envs, device=device)
        """[N] sum of the tracking score so far."""
        self.path = torch.zeros(num_envs, device=device)
        """[N] path length so far (m)."""
        self.single_steps = torch.zeros(num_envs, device=device)
        """[N] steps in single stance so far."""
        self.steps = torch.zeros(num_envs, device=device)
        """[N] steps so far."""
        self.totals = torch.zeros(num_cols, num_rows, len(METRICS), device=device)
        """[cols, rows, metrics] sums over finished episodes."""
        self.counts = torch.zeros(num_cols, num_rows, device=device)
        """[cols, rows] finished episodes."""

    def accumulate(self, near: torch.Tensor, tracking: torch.Tensor, step_xy: torch.Tensor,
                   single: torch.Tensor) -> None:
        """Add one step: near [N] bool, tracking [N] score, step_xy [N] distance moved, single [N] bool stance."""
        self.near_steps += near.float()
        self.single_steps += single.float()
        self.track_sum += tracking
        self.path += step_xy
        self.steps += 1

    def finish(self, ids: torch.Tensor, col: torch.Tensor, row: torch.Tensor, success: torch.Tensor) -> dict[str, torch.Tensor]:
        """Close the episodes of envs ``ids`` (their col/row/success [n]); return their metrics [n] and clear."""
        steps = self.steps[ids].clamp(min=1)
        values = {"success": success.float(), "target_near_ratio": self.near_steps[ids] / steps,
                  "tracking_vel": self.track_sum[ids] / steps, "distance": self.path[ids],
                  "single_stance": self.single_steps[ids] / steps}
        stacked = torch.stack([values[k] for k in METRICS], dim=-1)
        self.totals.index_put_((col, row), stacked, accumulate=True)
        self.counts.index_put_((col, row), torch.ones_like(success, dtype=torch.float), accumulate=True)
        for buf in (self.near_steps, self.track_sum, self.path, self.single_steps, self.steps):
            buf[ids] = 0
        return values

    def discard(self) -> None:
        """Drop every episode in progress without counting it (all envs restart)."""
        for buf in (self.near_steps, self.track_sum, self.path, self.single_steps, self.steps):
            buf.zero_()

    def summary(self, type_names: tuple[str, ...]) -> dict[str, dict[int, dict[str, float]]]:
        """type -> row -> metric -> mean over finished episodes (rows without episodes left out)."""
        out: dict[str, dict[int, dict[str, float]]] = {}
        mean = self.totals / self.counts.clamp(min=1)[..., None]
        for c, name in enumerate(type_names):
            rows = {}
            for r in range(self.counts.shape[1]):
                if self.counts[c, r] > 0:
                    rows[r] = {k: float(mean[c, r, i]) for i, k in enumerate(METRICS)} | {
                        "episodes": int(self.counts[c, r])}
            if rows:
                out[name] = rows
        return out
