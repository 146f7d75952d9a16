"""terrain_gen's smoke-profile bake for tests: 2 rows x 9 types of 4 m tiles at 5 cm."""

from __future__ import annotations

from pathlib import Path

import yaml

from shared.config import build

ROOT = Path(__file__).resolve().parents[1]


def bake_smoke_terrain(out: Path) -> dict[str, str]:
    """Bake pipeline.yaml's smoke terrain into ``out``; the env's terrain config (heightfield, tiles)."""
    from stages.terrain_gen.bake import bake
    from stages.terrain_gen.config import TerrainGenConfig
    from stages.terrain_gen.tile_table import write_tiles

    params = yaml.safe_load((ROOT / "pipeline.yaml").read_text())["profiles"]["smoke"]["terrain_gen"]
    cfg = build(TerrainGenConfig, params, "terrain_gen")
    baked = bake(cfg)
    baked.heightfield.save(out / "terrain.npz")
    write_tiles(baked, cfg, out / "tiles.parquet")
    return {"heightfield": str(out / "terrain.npz"), "tiles": str(out / "tiles.parquet")}
