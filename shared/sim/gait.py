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


def reference_cycle(motions: str | Path, clip: str, steps: int) -> ReferenceCycle:
    """The mean cycle (left touchdown to left touchdown) of ``clip`` in motions.parquet, each cycle
    resampled to ``steps`` phase bins; ValueError names the file and the clip when it has no full cycle."""
    path = Path(motions)
    table = pq.read_table(path, columns=["clip_index", "joint_pos", "contact_left", "base_lin_vel"])
    meta = json.loads((table.schema.metadata or {}).get(b"clips", b"[]"))
    index = {c.get("clip"): int(c["clip_index"]) for c in meta}
    if clip not in index:
        raise ValueError(f"{path}: env.gait.reference_clip: no clip {clip!r} (have {sorted(k for k in index if k)})")
    rows = np.asarray(table.column("clip_index").to_numpy()) == index[clip]
    q = np.asarray(table.column("joint_pos").to_pylist(), dtype=np.float64)[rows]  # [F, 29]
    vx = np.asarray(table.column("base_lin_vel").to_pylist(), dtype=np.float64)[rows, 0]
    down = left_touchdowns(np.asarray(table.column("contact_left").to_pylist())[rows])
    if len(down) < 2:
        raise ValueError(f"{path}: env.gait.reference_clip {clip!r}: fewer than two left touchdowns, no full cycle")
    cycles = []
    for a, b in zip(down[:-1], down[1:], strict=True):
        t = np.linspace(a, b, steps, endpoint=False)  # the cycle's frames at the clock's phases
        lo = np.floor(t).astype(int)
        w = (t - lo)[:, None]
        cycles.append(q[lo] * (1 - w) + q[np.minimum(lo + 1, len(q) - 1)] * w)
    mean = np.mean(cycles, axis=0)
    return ReferenceCycle(offsets=(mean - DEFAULT_JOINT_POS).astype(np.float32),
                          speed=float(vx[down[0]:down[-1]].mean()), cycles=len(cycles), clip=clip)


def amplitude(command: torch.Tensor, reference_speed: float, stand_threshold: float) -> torch.Tensor:
    """[N] gait amplitude from the command [N, 3]: its xy speed / the clip's speed, capped at 1; 0 when the
    whole command is below the stand threshold (the robot side computes the same, stages/deploy/runtime)."""
    speed = command[:, :2].norm(dim=-1)
    a = (speed / max(reference_speed, 1e-6)).clamp(0.0, 1.0)
    return torch.where(command.norm(dim=-1) > stand_threshold, a, torch.zeros_like(a))
