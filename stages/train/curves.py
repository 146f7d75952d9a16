"""``curves.png``: the training curves a reader checks first."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pyarrow as pa  # noqa: E402

PANELS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("mean reward", ("Train/mean_reward",)),
    ("mean episode length (steps)", ("Train/mean_episode_length",)),
    ("velocity tracking, single stance", ("metrics/tracking_vel", "reward/track_lin_vel", "reward/track_ang_vel",
                                          "metrics/single_stance")),
    ("L_pred", ("Loss/prediction",)),
    ("actor gradient norm", ("Loss/grad_norm_surrogate", "Loss/grad_norm_prediction")),
    ("discriminator output", ("Loss/disc_reference", "Loss/disc_policy")),
    ("style reward, D accuracy, D step fraction", ("Loss/style_reward", "Loss/disc_accuracy",
                                                   "Loss/disc_step_fraction")),
    ("curriculum: terrain level, command level", ("curriculum/mean_level", "curriculum/command_level")),
)
"""(title, metric columns) of each panel."""


def plot_curves(table: pa.Table, path: str | Path, title: str = "") -> None:
    """Plot the standard panels from a metrics table (columns that are absent are skipped)."""
    it = table["iteration"].to_pylist()
    fig, axes = plt.subplots(2, 4, figsize=(19, 7.5), constrained_layout=True)
    for ax, (name, cols) in zip(axes.flat, PANELS, strict=True):
        for c in cols:
            if c in table.column_names:
                ys = table[c].to_pylist()
                pts = [(x, y) for x, y in zip(it, ys, strict=True) if y is not None]
                if pts:
                    ax.plot(*zip(*pts, strict=True), label=c, lw=1.2)
        ax.set_title(name)
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "not logged", ha="center", va="center", transform=ax.transAxes)
    fig.suptitle(title)
    # No timestamp in the PNG: same data, same bytes.
    fig.savefig(path, dpi=100, metadata={"Software": None})
    plt.close(fig)
