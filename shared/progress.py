"""Progress bars for long loops inside stages, with an ETA.

Inside ``pipeline run`` a stage runs in a worker process whose stdout/stderr go
to its log; the worker reports progress as JSON lines on the file descriptor in
``PIPELINE_PROGRESS_FD`` and the engine draws them as rich bars. Run standalone
(``python -m stages.x``), the same calls draw a rich bar directly.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import TypeVar

T = TypeVar("T")
_FD_ENV = "PIPELINE_PROGRESS_FD"
_MIN_INTERVAL_S = 0.1


class Task:
    """One progress bar: ``advance`` it; the owner draws or forwards it."""

    def __init__(self, description: str, total: float | None):
        self.description = description
        """Label shown beside the bar."""
        self.total = total
        """Expected number of steps, or None when unknown."""
        self.completed = 0.0
        """Steps done so far."""
        self._last_emit = 0.0
        self._fd = int(os.environ[_FD_ENV]) if os.environ.get(_FD_ENV) else None
        self._rich = None
        if self._fd is None and os.environ.get("PIPELINE_NO_PROGRESS") != "1":
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self._rich = Progress(TextColumn("{task.description}"), BarColumn(),
                                  TextColumn("{task.completed:.0f}/{task.total}"),
                                  TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn(), transient=False)
            self._rich.start()
            self._rich_id = self._rich.add_task(description, total=total)

    def _emit(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_emit < _MIN_INTERVAL_S:
            return
        self._last_emit = now
        if self._fd is not None:
            msg = json.dumps({"desc": self.description, "total": self.total, "completed": self.completed})
            try:
                os.write(self._fd, (msg + "\n").encode())
            except OSError:  # the engine went away; progress is best-effort
                self._fd = None
        elif self._rich is not None:
            self._rich.update(self._rich_id, completed=self.completed)

    def advance(self, n: float = 1) -> None:
        """Mark ``n`` more steps done."""
        self.completed += n
        self._emit()

    def close(self) -> None:
        """Flush the final state and stop drawing."""
        self._emit(force=True)
        if self._rich is not None:
            self._rich.stop()


@contextmanager
def task(description: str, total: float | None = None) -> Iterator[Task]:
    """A progress bar for a manually advanced loop."""
    t = Task(description, total)
    try:
        yield t
    finally:
        t.close()


def track(iterable: Iterable[T], description: str = "", total: float | None = None) -> Iterator[T]:
    """Iterate ``iterable`` with a progress bar."""
    if total is None and hasattr(iterable, "__len__"):
        total = len(iterable)  # type: ignore[arg-type]
    with task(description, total) as t:
        for item in iterable:
            yield item
            t.advance()
