"""Per-iteration training metrics: rsl-rl's scalars, also as ``metrics.parquet``.

``MetricsWriter`` is an rsl-rl ``LogWriter`` (selected by ``train_cfg["logger"]``):
every scalar rsl-rl's logger emits (losses, mean reward and episode length, the
env's ``/reward/<term>`` sums, ``/metrics/*`` episode metrics, ``/curriculum/*``)
goes to TensorBoard and into one row per iteration. The table is written when
training stops, and the stage's progress bar advances once per iteration.
"""

from __future__ import annotations

import math
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
from rsl_rl.utils.log_writer import LogWriter

from shared.progress import Task


class MetricsWriter(LogWriter):
    """TensorBoard + an in-memory table of every scalar, one row per iteration."""

    def __init__(self, log_dir: str, metrics_path: str, tensorboard_dir: str, total_iterations: int,
                 first_iteration: int = 0):
        from torch.utils.tensorboard import SummaryWriter

        self.metrics_path = Path(metrics_path)
        """Where the table is written on ``stop``."""
        self.tensorboard = SummaryWriter(log_dir=tensorboard_dir, flush_secs=30)
        """TensorBoard event writer."""
        self.rows: dict[int, dict[str, float]] = {}
        """iteration -> {tag: value}."""
        self.progress = Task("train iterations", total_iterations)
        """Progress bar with ETA, advanced per logged iteration."""
        self._first = first_iteration

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        """Record one scalar (the logger emits one batch per iteration)."""
        value = float(scalar_value)
        self.tensorboard.add_scalar(tag, value, global_step)
        if tag.endswith("/time"):  # rsl-rl's wall-clock series: its step is seconds, not an iteration
            return
        if global_step not in self.rows:
            self.rows[global_step] = {}
            if global_step >= self._first:
                self.progress.advance()
        # Tags are rsl-rl's ("Loss/value") or the env's ("/reward/alive"); one column each.
        self.rows[global_step][tag.strip("/")] = value

    def table(self) -> pa.Table:
        """All rows, columns sorted, missing values as null."""
        iters = sorted(self.rows)
        cols = sorted({k for r in self.rows.values() for k in r})
        data = {"iteration": pa.array(iters, pa.int32())}
        for c in cols:
            data[c] = pa.array([self.rows[i].get(c) for i in iters], pa.float64())
        return pa.table(data)

    def stop(self) -> None:
        """Write metrics.parquet and close TensorBoard."""
        table = self.table()
        bad = [c for c in table.column_names[1:]
               if c.startswith("Loss/") and any(v is not None and not math.isfinite(v) for v in table[c].to_pylist())]
        table = table.replace_schema_metadata({"nonfinite_losses": ",".join(bad)})
        pq.write_table(table, self.metrics_path)
        self.tensorboard.close()
        self.progress.close()
