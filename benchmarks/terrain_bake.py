"""Bake time of the default terrain grid (10 rows x 9 types of 8 m tiles at 5 cm) on one core.

Writes artifacts/bench/terrain_bake.json: ``bake_s`` (median of repeats; target <= 10 s),
``type_<name>_s`` per terrain type, ``save_s`` / ``mesh_s`` / ``stage_s`` for the rest of
the stage, and ``ratio_bake_vs_fill`` against a baseline measured in the same run:
allocating the same float32 grid and copying a float64 tile into every tile slot,
the memory traffic any bake must pay.

Run: ``python benchmarks/terrain_bake.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "artifacts" / "bench" / "terrain_bake.json"


def _one_core() -> None:
    """Pin this process (and any BLAS pool) to a single core before numpy loads."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def measure(repeats: int = 3) -> dict[str, float]:
    """All figures, in seconds unless named otherwise."""
    import numpy as np

    from shared.config import build
    from shared.pipeline.context import StageContext
    from stages.terrain_gen.bake import bake, tile_rng
    from stages.terrain_gen.config import TerrainGenConfig
    from stages.terrain_gen.grid import GridLayout
    from stages.terrain_gen.meshes import grid_mesh
    from stages.terrain_gen.stage import run
    from stages.terrain_gen.tiles import build_tile

    cfg = build(TerrainGenConfig, {}, "terrain_gen")
    layout = GridLayout.from_config(cfg)
    bake(cfg)  # warm imports and caches
    bake_s = _median_time(lambda: bake(cfg), repeats)

    tile = np.ones((layout.tile_cells, layout.tile_cells))  # float64, like a builder's output

    def fill() -> None:
        heights = np.zeros(layout.shape, dtype=np.float32)
        for row in range(layout.num_rows):
            for col in range(layout.num_cols):
                sy, sx = layout.tile_slices(row, col)
                heights[sy, sx] = tile + 0.0

    fill_s = _median_time(fill, repeats)

    per_type: dict[str, float] = {}
    for col, terrain_type in enumerate(layout.column_types):
        def build_column(col=col, terrain_type=terrain_type) -> None:
            for row in range(layout.num_rows):
                build_tile(cfg, terrain_type, layout.difficulty(row), layout, tile_rng(cfg.seed, row, col))

        per_type[f"type_{terrain_type}_s"] = _median_time(build_column, repeats)

    baked = bake(cfg)
    with tempfile.TemporaryDirectory() as tmp:
        save_s = _median_time(lambda: baked.heightfield.save(Path(tmp) / "terrain.npz"), repeats)
        mesh_s = _median_time(lambda: grid_mesh(baked.heightfield), 1)
        os.environ.setdefault("PIPELINE_NO_PROGRESS", "1")
        stage_s = _median_time(lambda: run(cfg, StageContext.standalone("terrain_gen", Path(tmp) / "stage")), 1)

    ny, nx = layout.shape
    return {
        "bake_s": bake_s,
        "fill_s": fill_s,
        "ratio_bake_vs_fill": bake_s / fill_s,
        **per_type,
        "save_s": save_s,
        "mesh_s": mesh_s,
        "stage_s": stage_s,
        "grid_cells": float(nx * ny),
        "bake_target_s": 10.0,
        "repeats_count": float(repeats),
    }


def main(argv: list[str] | None = None) -> int:
    """Measure on one core and write the JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    _one_core()
    sys.path.insert(0, str(REPO))
    figures = measure(args.repeats)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(figures, indent=2, sort_keys=True) + "\n")
    for k, v in figures.items():
        print(f"{k:32s} {v:.4g}")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
