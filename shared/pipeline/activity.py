"""What the ``pipeline run`` in progress is doing, for ``pipeline status`` in another terminal.

The run holding ``.pipeline/run.lock`` keeps ``.pipeline/activity.json`` current: its PID and start
time, the stage it is running (since when, its log) and the last progress the stage reported
(``train iterations`` 12 of 280). A file whose PID is dead (a ``kill -9``-ed run) is ignored.
"""

from __future__ import annotations

import errno
import json
import os
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

ACTIVITY_NAME = "activity.json"
_MIN_INTERVAL_S = 1.0


def pid_alive(pid: int) -> bool:
    """Whether a process with this PID exists."""
    try:
        os.kill(pid, 0)
    except OSError as exc:
        return exc.errno == errno.EPERM
    return True


def now_iso() -> str:
    """The current UTC time, to the second."""
    return datetime.now(UTC).isoformat(timespec="seconds")


class Activity:
    """The writer side, owned by the run holding the lock."""

    def __init__(self, state_dir: Path):
        self.path = state_dir / ACTIVITY_NAME
        """The activity file."""
        self.record: dict[str, Any] = {"pid": os.getpid(), "started_at": now_iso(), "stage": None}
        """What is written."""
        self._last = 0.0
        self._dirty = False
        self._write()

    def _write(self) -> None:
        tmp = self.path.with_name(f".{ACTIVITY_NAME}.tmp{os.getpid()}")
        tmp.write_text(json.dumps(self.record))
        os.replace(tmp, self.path)  # a reader sees the old record or the new one, never half of one
        self._last = time.monotonic()
        self._dirty = False

    def stage(self, name: str, log: Path) -> None:
        """A stage has started."""
        self.record.update(stage=name, stage_started_at=now_iso(), log=str(log), progress=None)
        self._write()

    def stage_done(self) -> None:
        """The stage has ended (published or failed): nothing runs until the next ``stage``."""
        self.record.update(stage=None, stage_started_at=None, log=None, progress=None)
        self._write()

    def progress(self, event: dict[str, Any]) -> None:
        """The stage reported progress (written at most once a second)."""
        self.record["progress"] = {k: event.get(k) for k in ("desc", "completed", "total")}
        self._dirty = True
        self.flush()

    def flush(self) -> None:
        """Write pending progress once a second has passed since the last write (the engine polls this)."""
        if self._dirty and time.monotonic() - self._last >= _MIN_INTERVAL_S:
            self._write()

    def close(self) -> None:
        """The run is over."""
        self.path.unlink(missing_ok=True)


def current(state_dir: Path) -> dict[str, Any] | None:
    """The record of a live run, or None when no run is in progress."""
    try:
        rec = json.loads((state_dir / ACTIVITY_NAME).read_text())
    except (OSError, ValueError):
        return None
    pid = rec.get("pid")
    return rec if isinstance(pid, int) and pid_alive(pid) else None


def describe(rec: dict[str, Any]) -> str:
    """``running (PID 123, since 12:01:02 UTC, train iterations 12 of 280)``."""
    since = str(rec.get("stage_started_at") or rec.get("started_at", "?"))
    text = f"running (PID {rec['pid']}, since {since.replace('T', ' ').replace('+00:00', ' UTC')}"
    prog = rec.get("progress") or {}
    if prog.get("completed") is not None:
        total = prog.get("total")
        text += f", {prog.get('desc') or 'progress'} {prog['completed']:.0f}" + (f" of {total:.0f}" if total else "")
    return text + ")"
