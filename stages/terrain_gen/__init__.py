"""Stage terrain_gen: the paper's nine parkour terrains on a difficulty curriculum, baked to a heightfield.

The grid is ``num_rows`` difficulty rows (d = row / (num_rows - 1), along +y) by
``num_cols`` type columns (along +x) of square tiles (8 m), ringed by a flat border
and centred on the world origin. Every tile is a square pyramid around a flat spawn
platform at its centre, with a flat ring along its edges at height 0 that holds the
four goals (+x, +y, -x, -y, ``tile_size/2 - goal_ring/2`` = 3.775 m from the spawn),
so neighbouring tiles always meet on flat ground.

Paper type -> FACTS §4 family (config section), geometry:

==================== ================================ =========================================
paper type           FACTS §4 family (section)        geometry
==================== ================================ =========================================
Boxes                boxes (``boxes``)                20 boxes 0.8-1.5 m, height 0.05-0.45 m
Walk Over Obstacles  dense small obstacles            120 boxes 0.3-0.5 m, height 0.05-0.2 m
                     (``obstacles``)
Climb Slope          slope (``slope``)                inverted pyramid, rise/run 0-0.7
Rough ground         rough / perlin (``rough``)       noise peak 0-0.1 m
Up Stairs            stairs, inverted (``stairs``)    risers 0.05-0.23 m, tread 0.35 m, ascend
Climb Down           high platforms (``platforms``)   risers 0.05-0.45 m, tread 1.54 m, 4 m
                                                      platform on top, descend
Down stairs          stairs, pyramid (``stairs``)     risers 0.05-0.23 m, tread 0.35 m, descend
Climb Up             high platforms, inverted         risers 0.05-0.45 m, 4 m platform sunk,
                     (``platforms``)                  ascend
Gaps Crossing        gaps (``gaps``)                  pits 0.1-0.7 m wide, 0.4-0.6 m deep,
                                                      2.5 m platform, 0.9 m landings
==================== ================================ =========================================

Outputs (``artifacts/terrain_gen/``): ``terrain.npz`` (shared.heightfield format),
``tiles.parquet``, ``meshes/terrain.glb`` + ``meshes/tiles/r<row>_c<col>_<type>.glb``,
``preview.png``, ``profiles.png``. See README.md beside this file.
"""
