"""Reference AMP windows for the discriminator: 10 consecutive frames s̄_t, always inside one clip.

Reads the motion_retarget table (``motions.parquet``: one row per frame with the clip name
``clip``, the ``time`` and ``amp_state`` as a fixed-size list of 67) from a path or an in-memory
``pyarrow.Table``. Where the schema metadata states the AMP layout and joint velocity scale
(motion_retarget writes ``amp_layout`` and ``joint_vel_scale``), they must match shared/amp_state.py.
Frames are ordered by (clip, time); a window never spans two clips, and clips shorter than the
window contribute no windows.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import torch

from shared import amp_state


class ReferenceMotions:
    """All reference frames [F, 67] plus the start index of every valid window."""

    def __init__(self, states: torch.Tensor, window_starts: torch.Tensor, window: int, num_clips: int,
                 source: str) -> None:
        """Use ``from_table`` / ``load_reference_motions``; this takes already validated arrays."""
        self.states = states
        """Reference AMP frames [F, 67], clip by clip, time ascending."""
        self.window_starts = window_starts
        """[W] frame index of the first frame of every window that stays inside one clip."""
        self.window = window
        """Frames per window (10 = 8 history + 2 future)."""
        self.num_clips = num_clips
        """Clips that contribute at least one window."""
        self.source = source
        """Where the frames came from (for messages)."""
        self._offsets = torch.arange(window)

    @property
    def num_windows(self) -> int:
        """Number of distinct windows."""
        return int(self.window_starts.numel())

    def to(self, device: str | torch.device) -> ReferenceMotions:
        """Move the frames to ``device`` (in place); returns self."""
        self.states = self.states.to(device)
        self.window_starts = self.window_starts.to(device)
        self._offsets = self._offsets.to(device)
        return self

    def sample(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """n windows [n, 10, 67], uniform over all valid windows."""
        pick = torch.randint(self.num_windows, (n,), generator=generator, device=self.window_starts.device)
        rows = self.window_starts[pick].unsqueeze(1) + self._offsets  # [n, 10]
        return self.states[rows]

    def frame_mean_std(self, min_std: float = 1e-2) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-dimension mean and std [67] of all frames (std floored: constant dims stay finite)."""
        return self.states.mean(dim=0), self.states.std(dim=0).clamp_min(min_std)

    @classmethod
    def from_table(
        cls,
        table: pa.Table,
        window: int = 10,
        frame_dt: float | None = None,
        where: str = "motions table",
        clip_column: str = "clip",
        time_column: str = "time",
        state_column: str = "amp_state",
        dt_tolerance: float = 0.01,
    ) -> ReferenceMotions:
        """Validate and index a motions table.

        Args:
            frame_dt: expected spacing of frames in seconds (the policy dt, 0.02); a clip whose median
                spacing differs by more than ``dt_tolerance`` (relative) is an error. None skips the check.
        """
        for column in (clip_column, time_column, state_column):
            if column not in table.column_names:
                raise ValueError(f"{where}: missing column '{column}' (have {table.column_names})")
        if table.num_rows == 0:
            raise ValueError(f"{where}: no rows")
        _check_layout_metadata(table, where)
        state_type = table.schema.field(state_column).type
        if not (pa.types.is_fixed_size_list(state_type) or pa.types.is_list(state_type)):
            raise ValueError(f"{where}: column '{state_column}' must be a list of {amp_state.AMP_DIM}, got {state_type}")
        order = pc.sort_indices(table, sort_keys=[(clip_column, "ascending"), (time_column, "ascending")])
        table = table.take(order)
        states_col = table.column(state_column).combine_chunks()
        widths = pc.list_value_length(states_col).to_numpy(zero_copy_only=False)
        if np.any(widths != amp_state.AMP_DIM):
            bad = int(np.flatnonzero(widths != amp_state.AMP_DIM)[0])
            raise ValueError(f"{where}: '{state_column}' row {bad} has {int(widths[bad])} values, expected {amp_state.AMP_DIM}")
        states = np.array(states_col.flatten().to_numpy(zero_copy_only=False), dtype=np.float32)  # writable copy
        states = states.reshape(-1, amp_state.AMP_DIM)
        if not np.all(np.isfinite(states)):
            bad = int(np.flatnonzero(~np.isfinite(states).all(axis=1))[0])
            raise ValueError(f"{where}: '{state_column}' row {bad} is not finite")
        clips = table.column(clip_column).to_numpy(zero_copy_only=False)
        times = np.asarray(table.column(time_column).to_numpy(zero_copy_only=False), dtype=np.float64)

        # Clip boundaries: rows are sorted, so each clip is one contiguous run.
        change = np.flatnonzero(clips[1:] != clips[:-1]) + 1
        bounds = np.concatenate([[0], change, [len(clips)]])
        starts: list[np.ndarray] = []
        used = 0
        for begin, end in zip(bounds[:-1], bounds[1:], strict=True):
            clip_times = times[begin:end]
            steps = np.diff(clip_times)
            if np.any(steps <= 0):
                raise ValueError(f"{where}: clip {clips[begin]!r} has repeated or unordered '{time_column}' values")
            if frame_dt is not None and steps.size and abs(np.median(steps) - frame_dt) > dt_tolerance * frame_dt:
                raise ValueError(
                    f"{where}: clip {clips[begin]!r} frame spacing {np.median(steps):.5f} s differs from the "
                    f"policy dt {frame_dt} s"
                )
            if end - begin >= window:
                starts.append(np.arange(begin, end - window + 1))
                used += 1
        if not starts:
            raise ValueError(f"{where}: no clip has {window} frames, so there is no reference window")
        return cls(torch.from_numpy(states), torch.from_numpy(np.concatenate(starts)).long(), window, used, where)


def _check_layout_metadata(table: pa.Table, where: str) -> None:
    """Reject reference states written with another s_t layout or joint velocity scale than train uses."""
    meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
    if "amp_layout" in meta:
        layout = [tuple(item) for item in json.loads(meta["amp_layout"])]
        if layout != [tuple(item) for item in amp_state.LAYOUT]:
            raise ValueError(f"{where}: schema amp_layout {layout} differs from shared/amp_state.py {list(amp_state.LAYOUT)}")
    if "joint_vel_scale" in meta and float(meta["joint_vel_scale"]) != amp_state.JOINT_VEL_SCALE:
        raise ValueError(
            f"{where}: schema joint_vel_scale {meta['joint_vel_scale']} differs from {amp_state.JOINT_VEL_SCALE}"
        )


def load_reference_motions(source: str | Path | pa.Table, window: int = 10, frame_dt: float | None = None,
                           **columns: str) -> ReferenceMotions:
    """ReferenceMotions from a parquet path or a ``pyarrow.Table`` (``columns``: clip/time/state names)."""
    if isinstance(source, pa.Table):
        return ReferenceMotions.from_table(source, window, frame_dt, where="motions table", **columns)
    path = Path(source)
    if not path.is_file():
        raise FileNotFoundError(f"reference motions: {path} does not exist")
    return ReferenceMotions.from_table(pq.read_table(path), window, frame_dt, where=str(path), **columns)
