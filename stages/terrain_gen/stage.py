"""Entry point of the terrain_gen stage: bake the grid and write every artifact."""

from __future__ import annotations

from shared.pipeline.context import StageContext
from shared.progress import task

from .bake import bake
from .config import TerrainGenConfig
from .meshes import write_meshes
from .preview import write_preview, write_profiles
from .tile_table import write_tiles

OUTPUTS = ("terrain.npz", "tiles.parquet", "meshes/terrain.glb", "meshes/tiles", "preview.png", "profiles.png")
"""What the stage writes under its output folder (``meshes/tiles`` holds one GLB per tile)."""


def run(cfg: TerrainGenConfig, ctx: StageContext) -> None:
    """Bake the terrain grid; write the heightfield, tile table, meshes and pictures under ``ctx.out_dir``."""
    baked = bake(cfg)
    baked.heightfield.save(ctx.out("terrain.npz"))
    write_tiles(baked, cfg, ctx.out("tiles.parquet"))
    with task("terrain meshes", total=len(baked.tiles) + 1) as bar:
        write_meshes(baked, ctx.out("meshes/terrain.glb").parent, progress=bar)
    write_preview(baked, ctx.out("preview.png"))
    write_profiles(baked, ctx.out("profiles.png"))
