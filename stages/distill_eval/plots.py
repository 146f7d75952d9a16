"""Pictures from eval.parquet: success heatmap (type x row), noise-sweep curves, trajectory top views."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pyarrow as pa  # noqa: E402

from shared.heightfield import Heightfield  # noqa: E402


def success_heatmap(table: pa.Table, model: str, noise: str, types: list[str], path: Path) -> None:
    """Success % per terrain type (rows of the picture) and difficulty row (columns)."""
    rows = [r for r in table.select(["model", "noise", "terrain_type", "row", "success"]).to_pylist()
            if r["model"] == model and r["noise"] == noise]
    n_rows = max(r["row"] for r in rows) + 1
    grid = np.full((len(types), n_rows), np.nan)
    count = np.zeros((len(types), n_rows), int)
    for i, t in enumerate(types):
        for j in range(n_rows):
            sel = [r["success"] for r in rows if r["terrain_type"] == t and r["row"] == j]
            if sel:
                grid[i, j], count[i, j] = 100.0 * np.mean(sel), len(sel)
    fig, ax = plt.subplots(figsize=(1.2 + 0.8 * n_rows, 1.0 + 0.45 * len(types)))
    im = ax.imshow(grid, vmin=0, vmax=100, cmap="RdYlGn", aspect="auto")
    for i in range(len(types)):
        for j in range(n_rows):
            if count[i, j]:
                ax.text(j, i, f"{grid[i, j]:.0f}", ha="center", va="center", fontsize=8)
    ax.set_xticks(range(n_rows), [str(j) for j in range(n_rows)])
    ax.set_yticks(range(len(types)), types)
    ax.set_xlabel("difficulty row")
    ax.set_title(f"success % ({model}, noise {noise})", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.05)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def noise_sweep(table: pa.Table, model: str, types: list[str], path: Path) -> None:
    """Per corruption (columns): success % (top) and mean episode length (bottom, survival) vs strength,
    one curve per terrain type; clean is strength 0. Survival still shows a corruption's effect where
    no episode succeeds."""
    rows = [r for r in table.select(["model", "noise", "corruption", "strength", "terrain_type", "success",
                                     "duration_s"]).to_pylist() if r["model"] == model]
    corruptions = sorted({r["corruption"] for r in rows} - {"clean", "train"}) or ["train"]
    fig, axes = plt.subplots(2, len(corruptions), figsize=(3.2 * len(corruptions), 5.6), squeeze=False)
    for k, c in enumerate(corruptions):
        for t in types:
            curves: dict[float, list[dict]] = {}
            for r in rows:
                if r["terrain_type"] == t and (r["corruption"] == c or r["corruption"] == "clean"):
                    curves.setdefault(0.0 if r["corruption"] == "clean" else r["strength"], []).append(r)
            xs = sorted(curves)
            for ax, key, scale in ((axes[0][k], "success", 100.0), (axes[1][k], "duration_s", 1.0)):
                ax.plot(xs, [scale * np.mean([r[key] for r in curves[x]]) for x in xs], marker="o", ms=3, label=t)
        axes[0][k].set_title(c, fontsize=9)
        axes[0][k].set_ylim(-5, 105)
        axes[1][k].set_xlabel("strength")
    axes[0][0].set_ylabel("success %")
    axes[1][0].set_ylabel("mean episode length (s)")
    axes[0][-1].legend(fontsize=6, loc="lower left")
    fig.suptitle(f"depth-noise sweep ({model})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def trajectories(table: pa.Table, field: Heightfield, model: str, noise: str, path: Path, per_cell: int = 4) -> None:
    """Top view of the terrain with up to ``per_cell`` base paths per cell, green = success, red = failure."""
    rows = [r for r in table.select(["model", "noise", "terrain_type", "row", "episode", "success", "path_x",
                                     "path_y"]).to_pylist() if r["model"] == model and r["noise"] == noise]
    x0, y0 = field.origin
    sx, sy = field.size_xy
    # the view spans the evaluated episodes (plus 3 m: about half a cpu tile), not the whole grid
    px = [v for r in rows for v in r["path_x"]] or [x0, x0 + sx]
    py = [v for r in rows for v in r["path_y"]] or [y0, y0 + sy]
    lx = (max(x0, min(px) - 3.0), min(x0 + sx, max(px) + 3.0))
    ly = (max(y0, min(py) - 3.0), min(y0 + sy, max(py) + 3.0))
    fig, ax = plt.subplots(figsize=(8, min(12.0, 8 * (ly[1] - ly[0]) / (lx[1] - lx[0]) + 0.5)))
    ax.imshow(field.heights, origin="lower", extent=(x0, x0 + sx, y0, y0 + sy), cmap="gray")
    for r in rows:
        if r["episode"] < per_cell:
            ax.plot(r["path_x"], r["path_y"], color="tab:green" if r["success"] else "tab:red", lw=0.8, alpha=0.8)
    ax.set_xlim(*lx)
    ax.set_ylim(*ly)
    ax.set_title(f"base paths ({model}, noise {noise}): green success, red failure", fontsize=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def training_dynamics(metrics: dict[str, pa.Table], columns: tuple[str, ...], path: Path) -> None:
    """One panel per metrics column, one line per train instance over its iterations (the paper's
    training-dynamics figure); a column an instance did not log is left out of its panel."""
    fig, axes = plt.subplots(1, len(columns), figsize=(4.2 * len(columns), 3.4), squeeze=False,
                             constrained_layout=True)
    for ax, col in zip(axes[0], columns, strict=True):
        for name, table in metrics.items():
            if col not in table.column_names:
                continue
            pts = [(x, y) for x, y in zip(table["iteration"].to_pylist(), table[col].to_pylist(), strict=True)
                   if y is not None]
            if pts:
                ax.plot(*zip(*pts, strict=True), label=name, lw=1.2, marker="." if len(pts) < 20 else None)
        ax.set_title(col, fontsize=9)
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "not logged", ha="center", va="center", transform=ax.transAxes)
    fig.savefig(path, dpi=100, metadata={"Software": None})  # no timestamp: same data, same bytes
    plt.close(fig)


def distill_curves(metrics: pa.Table, path: Path, title: str) -> None:
    """distill_metrics.parquet: action loss, teacher-student action gap per terrain type, and p."""
    it = np.asarray(metrics["iteration"].to_pylist())
    cols = metrics.column_names
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.4))
    panels = [("action loss", [c for c in cols if c in ("behavior", "prediction")]),
              ("action gap (MSE) per terrain", [c for c in cols if c.startswith("action_gap_")]),
              ("teacher action probability p", [c for c in cols if c in ("teacher_prob", "teacher_acted_fraction")])]
    for ax, (name, keys) in zip(axes, panels, strict=True):
        for k in keys:
            v = np.asarray([np.nan if x is None else x for x in metrics[k].to_pylist()], float)
            ax.plot(it, v, label=k.removeprefix("action_gap_"))
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("iteration")
        if keys:
            ax.legend(fontsize=6)
    axes[0].set_yscale("log")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
