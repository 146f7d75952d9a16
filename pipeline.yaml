# The stage graph. `pipeline run` runs what is stale; see `pipeline run --help`.
# Params override each stage's config dataclass defaults (stages/<name>/config.py);
# profiles override params: smoke (tests, minutes), cpu (default, < 1 h on 2 cores),
# paper (the paper's scale, for a GPU).
default_profile: cpu

stages:
  terrain_gen:
    entry: stages.terrain_gen.stage:run
    params:
      seed: 0
    outs:
      - artifacts/terrain_gen/terrain.npz
      - artifacts/terrain_gen/tiles.parquet
      - artifacts/terrain_gen/meshes
      - artifacts/terrain_gen/preview.png
      - artifacts/terrain_gen/profiles.png

profiles:
  smoke:
    terrain_gen:
      num_rows: 2
      tile_size: 4.0
      border_width: 1.0
      platforms: {platform: 1.0, tread: 0.5}
      gaps: {platform: 1.0}
      boxes: {size: [0.4, 0.8], count: 8}
      obstacles: {count: 25}
  cpu: {}
  paper:
    terrain_gen: {num_rows: 10, num_cols: 9, tile_size: 8.0, resolution: 0.05}
