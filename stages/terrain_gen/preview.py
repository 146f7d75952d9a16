"""Pictures of the baked grid: a top-down height map with tile labels and per-type height profiles."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless; must precede pyplot
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .bake import BakedTerrain  # noqa: E402
from .config import DISPLAY_NAMES  # noqa: E402

_PNG_METADATA = {"Software": None}
"""Drop matplotlib's version stamp so the PNG bytes depend only on the picture."""


def write_preview(baked: BakedTerrain, path: str | Path) -> None:
    """preview.png: heights seen from above, type names over the columns, row and difficulty on the left."""
    layout, hf = baked.layout, baked.heightfield
    ex, ey = layout.extent
    extent = (-ex / 2, ex / 2, -ey / 2, ey / 2)
    fig_w = 14.0
    fig, ax = plt.subplots(figsize=(fig_w, fig_w * ey / ex * 0.92 + 1.2))
    lim = max(float(np.abs(hf.heights).max()), 1e-3)
    im = ax.imshow(hf.heights, origin="lower", extent=extent, cmap="terrain", vmin=-lim, vmax=lim,
                   interpolation="nearest")
    fig.colorbar(im, ax=ax, label="height (m)", fraction=0.03, pad=0.01)
    edges_y = [layout.tile_bounds(r, 0)[2] for r in range(layout.num_rows)] + [layout.tile_bounds(layout.num_rows - 1, 0)[3]]
    edges_x = [layout.tile_bounds(0, c)[0] for c in range(layout.num_cols)] + [layout.tile_bounds(0, layout.num_cols - 1)[1]]
    for y in edges_y:
        ax.axhline(y, color="k", lw=0.5)
    for x in edges_x:
        ax.axvline(x, color="k", lw=0.5)
    xs = [layout.tile_center(0, c)[0] for c in range(layout.num_cols)]
    ys = [layout.tile_center(r, 0)[1] for r in range(layout.num_rows)]
    ax.set_xticks(xs, [DISPLAY_NAMES[t] for t in layout.column_types], rotation=30, ha="left")
    ax.xaxis.tick_top()
    ax.set_yticks(ys, [f"row {r}  d={layout.difficulty(r):.2f}" for r in range(layout.num_rows)])
    spawns = np.array([t.spawn[:2] for t in baked.tiles])
    goals = np.array([g[:2] for t in baked.tiles for g in t.goals])
    ax.plot(spawns[:, 0], spawns[:, 1], "w^", ms=4, label="spawn")
    ax.plot(goals[:, 0], goals[:, 1], "r.", ms=3, label="goals")
    ax.legend(loc="lower right", fontsize=7, framealpha=0.8)
    ax.set_title(f"terrain_gen: {layout.num_rows} rows x {layout.num_cols} columns of {layout.tile_size:g} m tiles, "
                 f"{layout.resolution:g} m cells", pad=40)
    fig.tight_layout()
    fig.savefig(path, dpi=100, metadata=_PNG_METADATA)
    plt.close(fig)


def write_profiles(baked: BakedTerrain, path: str | Path) -> None:
    """profiles.png: for each type, height along +x through the tile centre at the easiest, middle and hardest rows."""
    layout = baked.layout
    first_col: dict[str, int] = {}
    for col, t in enumerate(layout.column_types):
        first_col.setdefault(t, col)
    rows = sorted({0, (layout.num_rows - 1) // 2, layout.num_rows - 1})
    ncols = min(3, len(first_col))
    nrows = -(-len(first_col) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5 * ncols, 3 * nrows), squeeze=False)
    u = layout.local_axis
    mid = layout.tile_cells // 2  # cell row just above the tile centre
    for ax, (terrain_type, col) in zip(axes.ravel(), first_col.items(), strict=False):
        for row in rows:
            t = baked.tile(row, col)
            ax.plot(u, baked.tile_heights(row, col)[mid], lw=1,
                    label=f"d={t.difficulty:.2f} ({t.build.feature} {t.build.feature_value:.3g})")
        ax.set_title(DISPLAY_NAMES[terrain_type])
        ax.set_xlabel("x from tile centre (m)")
        ax.set_ylabel("height (m)")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(first_col):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=100, metadata=_PNG_METADATA)
    plt.close(fig)
