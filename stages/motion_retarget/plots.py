"""A PNG per clip: joint trajectories and foot heights (with contacts), for a quick visual check."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from shared.g1 import JOINT_NAMES  # noqa: E402
from stages.motion_retarget.retarget import RetargetedClip  # noqa: E402

GROUPS = (("legs", range(0, 12)), ("waist and arms", range(12, 29)))
"""Panels of joint trajectories: (title, joint indices)."""


def plot_clip(path: Path, c: RetargetedClip) -> None:
    """Write ``path`` (PNG) for one retargeted clip."""
    t = [i / c.fps for i in range(c.num_frames)]
    fig, axes = plt.subplots(3, 1, figsize=(11, 9), sharex=True)
    for ax, (title, idx) in zip(axes[:2], GROUPS, strict=True):
        for j in idx:
            ax.plot(t, c.q[:, 7 + j], lw=0.9, label=JOINT_NAMES[j].removesuffix("_joint"))
        ax.set_ylabel("rad")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=5, ncol=6, loc="upper right")
    ax = axes[2]
    for i, (side, col) in enumerate((("left", "tab:blue"), ("right", "tab:red"))):
        ax.plot(t, c.sole_height[:, i], color=col, lw=1.0, label=f"{side} sole height")
        ax.fill_between(t, 0, 1, where=c.contacts[:, i], color=col, alpha=0.12, transform=ax.get_xaxis_transform(),
                        label=f"{side} contact")
    ax.set_ylabel("m above terrain")
    ax.set_xlabel("s")
    ax.legend(fontsize=6, loc="upper right")
    verdict = "kept" if c.kept else "DROPPED: " + "; ".join(c.quality.reasons)
    fig.suptitle(f"{c.name} ({c.kind}, {c.duration:.1f} s) - {verdict}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
