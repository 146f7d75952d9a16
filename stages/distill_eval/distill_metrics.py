"""``distill_metrics.parquet``: one row per DAgger iteration of every scalar rsl-rl's logger emits.

An rsl-rl ``LogWriter`` (``train_cfg["logger"]``): the algorithm's loss dict arrives as ``Loss/<key>``
(behavior, prediction, teacher_prob, action_gap_<terrain type>, ...) and is stored without the prefix.
"""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
from rsl_rl.utils.log_writer import LogWriter

from shared.progress import Task


class DistillMetrics(LogWriter):
    """An in-memory table of every scalar, written on ``stop``."""

    def __init__(self, log_dir: str, metrics_path: str, total_iterations: int, first_iteration: int = 0):
        self.metrics_path = Path(metrics_path)
        self.rows: dict[int, dict[str, float]] = {}
        """iteration -> {tag: value}."""
        self.progress = Task("distill iterations", total_iterations)
        self._first = first_iteration

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        """Record one scalar; rsl-rl's wall-clock series (step in seconds) is skipped."""
        if tag.endswith("/time"):
            return
        if global_step not in self.rows:
            self.rows[global_step] = {}
            if global_step >= self._first:
                self.progress.advance()
        key = tag.strip("/")
        self.rows[global_step][key.removeprefix("Loss/")] = float(scalar_value)

    def table(self) -> pa.Table:
        """All rows, columns sorted, missing values as null."""
        iters = sorted(self.rows)
        cols = sorted({k for r in self.rows.values() for k in r})
        data = {"iteration": pa.array(iters, pa.int32())}
        for c in cols:
            data[c] = pa.array([self.rows[i].get(c) for i in iters], pa.float64())
        return pa.table(data)

    def stop(self) -> None:
        pq.write_table(self.table(), self.metrics_path)
        self.progress.close()
