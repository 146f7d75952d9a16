"""tiles.parquet: one row per tile with its type, difficulty, spawn, goals and built feature sizes."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from shared.config import to_dict

from .bake import BakedTerrain
from .config import DISPLAY_NAMES, FAMILY, TerrainGenConfig

PARAM_COLUMNS: dict[str, pa.DataType] = {
    "riser_height": pa.float64(),
    "tread": pa.float64(),
    "num_steps": pa.int32(),
    "platform_width": pa.float64(),
    "platform_height": pa.float64(),
    "slope": pa.float64(),
    "slope_deg": pa.float64(),
    "ramp_length": pa.float64(),
    "gap_width": pa.float64(),
    "gap_depth": pa.float64(),
    "num_gaps": pa.int32(),
    "landing_width": pa.float64(),
    "noise_amplitude": pa.float64(),
    "noise_wavelength": pa.float64(),
    "noise_octaves": pa.int32(),
    "box_height": pa.float64(),
    "num_boxes": pa.int32(),
    "box_size_min": pa.float64(),
    "box_size_max": pa.float64(),
    "box_clearance": pa.float64(),
}
"""Feature columns (null where a type has no such feature); every builder param must be one of these."""

POINT = pa.struct([("x", pa.float64()), ("y", pa.float64()), ("z", pa.float64())])
BOX = pa.struct([("x_min", pa.float64()), ("x_max", pa.float64()), ("y_min", pa.float64()),
                 ("y_max", pa.float64()), ("height", pa.float64())])


def tiles_table(baked: BakedTerrain, cfg: TerrainGenConfig) -> pa.Table:
    """The per-tile table, with the grid layout and config as JSON schema metadata."""
    res = baked.layout.resolution
    cols: dict[str, list] = {k: [] for k in (
        "row", "col", "type", "name", "family", "difficulty", "center_x", "center_y", "x_min", "x_max",
        "y_min", "y_max", "spawn_x", "spawn_y", "spawn_z", "spawn_yaw", "goals", "feature", "feature_value",
        "height_min", "height_max", "boxes")}
    params: dict[str, list] = {k: [] for k in PARAM_COLUMNS}
    for t in baked.tiles:
        unknown = set(t.build.params) - set(PARAM_COLUMNS)
        if unknown:
            raise KeyError(f"{t.terrain_type}: builder params {sorted(unknown)} have no column in tiles.parquet")
        x0, x1, y0, y1 = t.bounds
        h = baked.tile_heights(t.row, t.col)
        cols["row"].append(t.row)
        cols["col"].append(t.col)
        cols["type"].append(t.terrain_type)
        cols["name"].append(DISPLAY_NAMES[t.terrain_type])
        cols["family"].append(FAMILY[t.terrain_type])
        cols["difficulty"].append(t.difficulty)
        cols["center_x"].append(t.center[0])
        cols["center_y"].append(t.center[1])
        for k, v in zip(("x_min", "x_max", "y_min", "y_max"), t.bounds, strict=True):
            cols[k].append(v)
        for k, v in zip(("spawn_x", "spawn_y", "spawn_z", "spawn_yaw"), t.spawn, strict=True):
            cols[k].append(v)
        cols["goals"].append([{"x": x, "y": y, "z": z} for x, y, z in t.goals])
        cols["feature"].append(t.build.feature)
        cols["feature_value"].append(t.build.feature_value)
        cols["height_min"].append(float(h.min()))
        cols["height_max"].append(float(h.max()))
        cols["boxes"].append([{"x_min": x0 + b.i0 * res, "x_max": x0 + b.i1 * res, "y_min": y0 + b.j0 * res,
                               "y_max": y0 + b.j1 * res, "height": b.height} for b in t.build.boxes])
        for k in PARAM_COLUMNS:
            params[k].append(t.build.params.get(k))
    types = {"row": pa.int32(), "col": pa.int32(), "type": pa.string(), "name": pa.string(),
             "family": pa.string(), "goals": pa.list_(POINT), "feature": pa.string(), "boxes": pa.list_(BOX)}
    arrays = {k: pa.array(v, type=types.get(k, pa.float64())) for k, v in cols.items()}
    arrays.update({k: pa.array(v, type=PARAM_COLUMNS[k]) for k, v in params.items()})
    layout = baked.layout
    meta = {
        "heightfield": "terrain.npz",
        "num_rows": layout.num_rows,
        "num_cols": layout.num_cols,
        "column_types": list(layout.column_types),
        "tile_size": layout.tile_size,
        "resolution": res,
        "extent": list(layout.extent),
        "config": to_dict(cfg),
    }
    table = pa.table(arrays)
    return table.replace_schema_metadata({"terrain_gen": json.dumps(meta, sort_keys=True)})


def write_tiles(baked: BakedTerrain, cfg: TerrainGenConfig, path: str | Path) -> None:
    """Write tiles.parquet (byte-deterministic: no timestamps in parquet)."""
    pq.write_table(tiles_table(baked, cfg), path, compression="zstd")
