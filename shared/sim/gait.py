"""The gait clock's reference cycle: one walking cycle of a retargeted clip as joint offsets by phase.

With ``env.gait.reference_clip`` set, the PD target is default + amplitude x cycle(phi) + action x scale:
the policy's action is a residual around a periodic walking gait (reference-guided RL, as Xie et al.
2018 trained Cassie from a reference trajectory), so exploration starts from stepping instead of from
a stand. The amplitude follows the commanded speed (0 standing, 1 at the clip's own speed)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

from shared.g1 import DEFAULT_JOINT_POS


@dataclass(frozen=True)
class ReferenceCycle:
    """One gait cycle of a clip, resampled to the clock's control steps."""

    offsets: np.ndarray
    """[K, 29] joint positions minus the default pose at phase k / K (k = 0: the left foot touches down)."""
    speed: float
    """The clip's mean forward base speed (m/s): amplitude 1 at this commanded speed."""
    cycles: int
    """Complete cycles averaged."""
    clip: str
    """Name of the source clip."""


def left_touchdowns(contact_left: np.ndarray) -> np.ndarray:
    """Frame indices where the left foot's contact goes from 0 to 1."""
    c = np.asarray(contact_left).astype(np.int8)
    return np.nonzero(np.diff(c) == 1)[0] + 1


def _mean_cycle(motions: str | Path, clip: str, steps: int, field: str,
                yaw: bool = False) -> tuple[np.ndarray, float, float, int]:
    """(mean joint positions [steps, 29] from left touchdown to left touchdown, mean forward speed, mean yaw
    rate (NaN unless ``yaw``), cycles) of ``clip``; ValueError names the file, the ``field`` and the clip."""
    path = Path(motions)
    table = pq.read_table(path, columns=["clip_index", "joint_pos", "contact_left", "base_lin_vel"]
                          + (["base_ang_vel"] if yaw else []))
    meta = json.loads((table.schema.metadata or {}).get(b"clips", b"[]"))
    index = {c.get("clip"): int(c["clip_index"]) for c in meta}
    if clip not in index:
        raise ValueError(f"{path}: env.gait.{field}: no clip {clip!r} (have {sorted(k for k in index if k)})")
    rows = np.asarray(table.column("clip_index").to_numpy()) == index[clip]
    q = np.asarray(table.column("joint_pos").to_pylist(), dtype=np.float64)[rows]  # [F, 29]
    vx = np.asarray(table.column("base_lin_vel").to_pylist(), dtype=np.float64)[rows, 0]
    wz = np.asarray(table.column("base_ang_vel").to_pylist(), dtype=np.float64)[rows, 2] if yaw else None
    down = left_touchdowns(np.asarray(table.column("contact_left").to_pylist())[rows])
    if len(down) < 2:
        raise ValueError(f"{path}: env.gait.{field} {clip!r}: fewer than two left touchdowns, no full cycle")
    cycles = []
    for a, b in zip(down[:-1], down[1:], strict=True):
        t = np.linspace(a, b, steps, endpoint=False)  # the cycle's frames at the clock's phases
        lo = np.floor(t).astype(int)
        w = (t - lo)[:, None]
        cycles.append(q[lo] * (1 - w) + q[np.minimum(lo + 1, len(q) - 1)] * w)
    span = slice(down[0], down[-1])
    rate = float(wz[span].mean()) if yaw else float("nan")
    return np.mean(cycles, axis=0), float(vx[span].mean()), rate, len(cycles)


def reference_cycle(motions: str | Path, clip: str, steps: int) -> ReferenceCycle:
    """The mean cycle (left touchdown to left touchdown) of ``clip`` in motions.parquet, each cycle
    resampled to ``steps`` phase bins; ValueError names the file and the clip when it has no full cycle."""
    mean, speed, _, cycles = _mean_cycle(motions, clip, steps, "reference_clip")
    return ReferenceCycle(offsets=(mean - DEFAULT_JOINT_POS).astype(np.float32), speed=speed, cycles=cycles, clip=clip)


@dataclass(frozen=True)
class TurnCycle:
    """What turning adds to the walking cycle: half the difference of a left- and a right-turning clip's cycles."""

    offsets: np.ndarray
    """[K, 29] (left cycle - right cycle) / 2 by phase bin: the offsets at turn amplitude 1."""
    rate: float
    """(left yaw rate - right yaw rate) / 2 of the clips (rad/s): turn amplitude 1 at this yaw command."""


def turn_cycle(motions: str | Path, left: str, right: str, steps: int) -> TurnCycle:
    """The turn cycle of two clips turning left and right (``env.gait.turn_clips``); ValueError when they do not."""
    ql, _, wl, _ = _mean_cycle(motions, left, steps, "turn_clips", yaw=True)
    qr, _, wr, _ = _mean_cycle(motions, right, steps, "turn_clips", yaw=True)
    rate = (wl - wr) / 2
    if rate <= 0.05:
        raise ValueError(f"{motions}: env.gait.turn_clips: {left!r} turns at {wl:.3f} rad/s and {right!r} at "
                         f"{wr:.3f} rad/s; the first must turn left (> 0) and the second right")
    return TurnCycle(offsets=((ql - qr) / 2).astype(np.float32), rate=float(rate))


def turn_amplitude(command: torch.Tensor, rate: float, stand_threshold: float) -> torch.Tensor:
    """[N] the turn cycle's amplitude: the yaw command / the clips' rate, clipped to +-1; 0 under a stand command."""
    a = (command[:, 2] / rate).clamp(-1.0, 1.0)
    return torch.where(command.norm(dim=-1) > stand_threshold, a, torch.zeros_like(a))


def amplitude(command: torch.Tensor, reference_speed: float, stand_threshold: float,
              turn_rate: float | None = None, stand_amplitude: float = 0.0) -> torch.Tensor:
    """[N] gait amplitude from the command [N, 3]: its xy speed / the clip's speed, capped at 1; 0 when the
    whole command is below the stand threshold; never below ``stand_amplitude`` (stepping in place) (the
    robot side computes the same, stages/deploy/runtime). With a turn cycle (``turn_rate``) a turn steps
    too: the larger of that and |yaw rate| / turn_rate."""
    speed = command[:, :2].norm(dim=-1)
    a = (speed / max(reference_speed, 1e-6)).clamp(0.0, 1.0)
    if turn_rate is not None:
        a = torch.maximum(a, (command[:, 2].abs() / turn_rate).clamp(max=1.0))
    a = torch.where(command.norm(dim=-1) > stand_threshold, a, torch.zeros_like(a))
    return a.clamp(min=stand_amplitude)
