"""The reference dataset at a glance: per-joint spread of the kept clips (joint_stats.parquet + a plot).

The AMP discriminator separates reference from policy windows by any feature the reference
never moves, so the stage reports, for each of the 29 joints over every kept frame, its
standard deviation and range (and those of its velocity), and names the joints below
``STILL_STD_RAD`` in the log.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from shared.g1 import JOINT_LOWER, JOINT_NAMES, JOINT_UPPER
from stages.motion_retarget.retarget import RetargetedClip

STILL_STD_RAD = 0.02
"""A joint whose position std over the kept set is below this is reported as held still."""


def joint_stats(kept: list[RetargetedClip]) -> pa.Table:
    """One row per joint: mean, std, min, max, range of position (rad) and std of velocity (rad/s)."""
    if not kept:
        q = np.zeros((0, len(JOINT_NAMES)))
        dq = q
    else:
        q = np.concatenate([c.q[:, 7:] for c in kept])
        dq = np.concatenate([c.vel.joint_vel for c in kept])
    empty = len(q) == 0

    def stat(f, x):
        return np.full(len(JOINT_NAMES), np.nan) if empty else f(x, axis=0)

    lo, hi = stat(np.min, q), stat(np.max, q)
    std = stat(np.std, q)
    return pa.table({
        "joint": pa.array(JOINT_NAMES, pa.string()),
        "index": pa.array(np.arange(len(JOINT_NAMES)), pa.int32()),
        "pos_mean_rad": stat(np.mean, q), "pos_std_rad": std, "pos_min_rad": lo, "pos_max_rad": hi,
        "pos_range_rad": hi - lo, "range_of_limits": (hi - lo) / (JOINT_UPPER - JOINT_LOWER),
        "vel_std_radps": stat(np.std, dq),
        "held_still": pa.array(~(std >= STILL_STD_RAD), pa.bool_()),
        "frames": pa.array(np.full(len(JOINT_NAMES), len(q)), pa.int64()),
    })


def still_joints(table: pa.Table) -> list[str]:
    """Joints whose std is below ``STILL_STD_RAD`` (all of them when nothing was kept)."""
    return [j for j, s in zip(table["joint"].to_pylist(), table["held_still"].to_pylist(), strict=True) if s]


def write_joint_stats(path: Path, table: pa.Table) -> None:
    """joint_stats.parquet."""
    pq.write_table(table, path)


def plot_joint_stats(path: Path, table: pa.Table) -> None:
    """Bars of each joint's std and range over the kept set, with the held-still line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n.removesuffix("_joint") for n in table["joint"].to_pylist()]
    std = np.nan_to_num(table["pos_std_rad"].to_numpy(zero_copy_only=False))
    rng = np.nan_to_num(table["pos_range_rad"].to_numpy(zero_copy_only=False))
    y = np.arange(len(names))
    fig, axes = plt.subplots(1, 2, figsize=(11, 8), sharey=True)
    still = std < STILL_STD_RAD
    axes[0].barh(y, std, color=np.where(still, "tab:red", "tab:blue"))
    axes[0].axvline(STILL_STD_RAD, color="k", lw=0.8, ls="--", label=f"{STILL_STD_RAD} rad")
    axes[0].set_xlabel("position std (rad)")
    axes[0].legend(fontsize=7)
    axes[1].barh(y, rng, color="tab:gray")
    axes[1].set_xlabel("position range over the kept set (rad)")
    axes[0].set_yticks(y, names, fontsize=7)
    axes[0].invert_yaxis()
    frames = int(table["frames"][0].as_py()) if len(table) else 0
    fig.suptitle(f"Reference joint spread over {frames} kept frames (red: std < {STILL_STD_RAD} rad)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
