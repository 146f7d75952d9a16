"""terrain_gen: geometry measured from the baked heightfield, flat spawn/goal patches,
reachability, determinism, meshes and bad input."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import trimesh
from scipy import ndimage

from shared.config import ConfigError, build
from shared.heightfield import Heightfield
from shared.pipeline.context import StageContext
from stages.terrain_gen.config import TERRAIN_TYPES, TerrainGenConfig
from stages.terrain_gen.stage import run

FLAT_TOL = 1e-6  # m; heights are float32, features are >= 5 cm
STEP_BOUND = 0.1  # m; the largest height step a path on the easiest row may take
STRIDE_CELLS = 3  # a path may step over at most 2 cells (0.1 m) of pit, as a foot does


def lerp(rng, d):
    return rng[0] + d * (rng[1] - rng[0])


@pytest.fixture(scope="module", autouse=True)
def _no_progress_bars():
    old = os.environ.get("PIPELINE_NO_PROGRESS")
    os.environ["PIPELINE_NO_PROGRESS"] = "1"
    yield
    if old is None:
        del os.environ["PIPELINE_NO_PROGRESS"]
    else:
        os.environ["PIPELINE_NO_PROGRESS"] = old


def _bake_to(out: Path, params: dict) -> Path:
    run(build(TerrainGenConfig, params, "terrain_gen"), StageContext.standalone("terrain_gen", out))
    return out


@pytest.fixture(scope="module")
def default_out(tmp_path_factory) -> Path:
    """The default grid (10 rows x 9 types of 8 m tiles at 5 cm), baked once."""
    return _bake_to(tmp_path_factory.mktemp("tg_default"), {})


@pytest.fixture(scope="module")
def grid(default_out):
    """(heightfield, tiles as a list of dicts, default config) read back from the files."""
    hf = Heightfield.load(default_out / "terrain.npz")
    tiles = pq.read_table(default_out / "tiles.parquet").to_pylist()
    return hf, tiles, TerrainGenConfig()


def tile_cells(hf: Heightfield, t: dict) -> np.ndarray:
    """[n, n] heights of one tile, located by the bounds in tiles.parquet."""
    res = hf.resolution
    i0 = round((t["x_min"] + res / 2 - hf.origin[0]) / res)
    j0 = round((t["y_min"] + res / 2 - hf.origin[1]) / res)
    n = round((t["x_max"] - t["x_min"]) / res)
    return hf.heights[j0:j0 + n, i0:i0 + n].astype(np.float64)


def outward_profile(h: np.ndarray) -> np.ndarray:
    """Heights from the tile centre to its +x edge along the cell row just above the centre."""
    n = h.shape[0]
    return h[n // 2, n // 2:]


def plateaus(profile: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(levels, lengths in cells) of the runs of equal height along a profile."""
    breaks = np.flatnonzero(np.abs(np.diff(profile)) > FLAT_TOL) + 1
    starts = np.concatenate([[0], breaks])
    lengths = np.diff(np.concatenate([starts, [len(profile)]]))
    return profile[starts], lengths


def tiles_of(tiles, terrain_type, rows=(0, 4, 9)):
    found = [t for t in tiles if t["type"] == terrain_type and t["row"] in rows]
    assert len(found) == len(rows), f"{terrain_type}: expected rows {rows}"
    return found


# ---------------------------------------------------------------- layout


def test_grid_layout(grid, default_out):
    hf, tiles, cfg = grid
    assert hf.resolution == pytest.approx(0.05)
    assert len(tiles) == 90
    assert sorted({t["type"] for t in tiles}) == sorted(TERRAIN_TYPES)
    for t in tiles:
        assert t["x_max"] - t["x_min"] == pytest.approx(8.0)
        assert t["difficulty"] == pytest.approx(t["row"] / 9)
        assert t["type"] == TERRAIN_TYPES[t["col"]]  # equal proportions: one column per type, paper order
    # grid + 2 m border, cell centres half a cell inside the outer edge
    ny, nx = hf.shape
    assert (nx * 0.05, ny * 0.05) == (pytest.approx(9 * 8 + 4), pytest.approx(10 * 8 + 4))
    assert hf.center_xy == (pytest.approx(0.0), pytest.approx(0.0))
    border = round(2.0 / 0.05)
    assert np.all(hf.heights[:border] == 0) and np.all(hf.heights[:, -border:] == 0)
    meta = json.loads(pq.read_schema(default_out / "tiles.parquet").metadata[b"terrain_gen"])
    assert meta["column_types"] == list(TERRAIN_TYPES) and meta["num_rows"] == 10


def test_proportions_share_columns():
    from stages.terrain_gen.grid import allocate_columns

    cols = allocate_columns({"rough_ground": 2.0, "up_stairs": 1.0, "boxes": 0.0}, 6)
    assert cols == ("rough_ground",) * 4 + ("up_stairs",) * 2


# ---------------------------------------------------------------- geometry per type


@pytest.mark.parametrize("terrain_type,ascend", [("up_stairs", True), ("down_stairs", False)])
def test_stairs_risers_and_treads(grid, terrain_type, ascend):
    hf, tiles, cfg = grid
    for t in tiles_of(tiles, terrain_type):
        levels, lengths = plateaus(outward_profile(tile_cells(hf, t)))
        risers = np.diff(levels)
        want = lerp(cfg.stairs.riser, t["difficulty"])
        assert np.allclose(risers, want if ascend else -want, atol=1e-5), (t["row"], risers)
        assert len(risers) == t["num_steps"] == 8
        assert lengths[0] * 0.05 == pytest.approx(cfg.stairs.platform / 2)  # half the platform
        assert np.all(lengths[1:-1] * 0.05 == pytest.approx(0.35))  # every tread
        assert lengths[-1] * 0.05 >= cfg.goal_ring  # flat ring at the edge
        assert levels[-1] == 0.0
        assert t["riser_height"] == pytest.approx(want) and t["tread"] == pytest.approx(0.35)


@pytest.mark.parametrize("terrain_type,ascend", [("climb_up", True), ("climb_down", False)])
def test_climb_platform_heights(grid, terrain_type, ascend):
    hf, tiles, cfg = grid
    for t in tiles_of(tiles, terrain_type):
        levels, lengths = plateaus(outward_profile(tile_cells(hf, t)))
        h = lerp(cfg.platforms.riser, t["difficulty"])
        sign = -1 if ascend else 1
        assert np.allclose(levels, [2 * sign * h, sign * h, 0.0], atol=1e-5), (t["row"], levels)
        assert lengths[0] * 0.05 == pytest.approx(2.0)  # the 4 m platform
        assert abs(lengths[1] * 0.05 - cfg.platforms.tread) <= 0.05 / 2 + 1e-9  # 1.54 m snapped to cells
        assert lengths[1] * 0.05 == pytest.approx(t["tread"])
        assert t["platform_height"] == pytest.approx(2 * sign * h)
        # the whole platform is one level: the spawn stands on it
        n = round(8 / 0.05)
        centre = tile_cells(hf, t)[n // 2 - 40:n // 2 + 40, n // 2 - 40:n // 2 + 40]
        assert np.ptp(centre) < FLAT_TOL and t["spawn_z"] == pytest.approx(2 * sign * h, abs=1e-5)


def test_gap_widths_and_depths(grid):
    hf, tiles, cfg = grid
    for t in tiles_of(tiles, "gaps_crossing"):
        d = t["difficulty"]
        h = tile_cells(hf, t)
        levels, lengths = plateaus(outward_profile(h))
        pits = levels < 0
        width, depth = lerp(cfg.gaps.width, d), lerp(cfg.gaps.depth, d)
        assert pits.sum() == t["num_gaps"] >= 1
        assert np.all(np.abs(lengths[pits] * 0.05 - width) <= 0.05 / 2 + 1e-9), (t["row"], lengths[pits])
        assert np.allclose(levels[pits], -depth, atol=1e-6)
        assert depth >= 0.4  # deep enough that a foot in the pit fails the step
        assert np.all(levels[~pits] == 0.0)
        assert lengths[0] * 0.05 == pytest.approx(1.25)  # half of the 2.5 m platform
        # the pits are closed square rings: the same widths along +y as along +x
        n = h.shape[0]
        lev_y, len_y = plateaus(h[n // 2:, n // 2])
        assert np.array_equal(len_y[lev_y < 0], lengths[pits])
    assert tiles_of(tiles, "gaps_crossing", rows=(9,))[0]["gap_width"] == pytest.approx(0.7)


def test_slope_angle(grid):
    hf, tiles, cfg = grid
    for t in tiles_of(tiles, "climb_slope"):
        prof = outward_profile(tile_cells(hf, t))
        u = (np.arange(len(prof)) + 0.5) * 0.05
        ramp = (u > 1.0) & (u < 8 / 2 - cfg.goal_ring)
        measured = np.polyfit(u[ramp], prof[ramp], 1)[0]
        want = lerp(cfg.slope.slope, t["difficulty"])
        assert measured == pytest.approx(want, abs=1e-4)
        assert math.degrees(math.atan(measured)) == pytest.approx(t["slope_deg"], abs=0.01)
        assert np.ptp(prof[u < 1.0]) < FLAT_TOL  # flat platform at the bottom
        assert np.all(np.diff(prof) >= -FLAT_TOL)  # climbs outward


@pytest.mark.parametrize("terrain_type,section", [("boxes", "boxes"), ("walk_over_obstacles", "obstacles")])
def test_box_heights_and_footprints(grid, terrain_type, section):
    hf, tiles, cfg = grid
    sec = getattr(cfg, section)
    for t in tiles_of(tiles, terrain_type):
        h = tile_cells(hf, t)
        labels, count = ndimage.label(h > FLAT_TOL)
        assert count == t["num_boxes"] == len(t["boxes"])
        assert count >= 0.75 * sec.count  # nearly all wanted boxes fit
        want_h = lerp(sec.height, t["difficulty"])
        measured = []
        for k, (sy, sx) in enumerate(ndimage.find_objects(labels), start=1):
            block = h[sy, sx]
            assert np.all(labels[sy, sx] == k), "a box footprint is not a rectangle"
            assert np.allclose(block, want_h, atol=1e-6)
            w, depth = (sx.stop - sx.start) * 0.05, (sy.stop - sy.start) * 0.05
            for side in (w, depth):
                assert sec.size[0] - 1e-9 <= side <= sec.size[1] + 1e-9
            measured.append((round(t["x_min"] + sx.start * 0.05, 6), round(t["y_min"] + sy.start * 0.05, 6),
                             round(w, 6), round(depth, 6)))
        recorded = [(round(b["x_min"], 6), round(b["y_min"], 6), round(b["x_max"] - b["x_min"], 6),
                     round(b["y_max"] - b["y_min"], 6)) for b in t["boxes"]]
        assert sorted(measured) == sorted(recorded)
        # boxes keep clear of each other: dilating one by less than the clearance never touches another
        c = round(sec.clearance / 0.05)
        for k in range(1, count + 1):
            grown = ndimage.binary_dilation(labels == k, np.ones((3, 3), bool), iterations=c - 1) if c > 1 else labels == k
            assert set(np.unique(labels[grown])) <= {0, k}


def test_rough_amplitude(grid):
    hf, tiles, cfg = grid
    for t in tiles_of(tiles, "rough_ground"):
        h = tile_cells(hf, t)
        amp = lerp(cfg.rough.amplitude, t["difficulty"])
        assert np.abs(h).max() == pytest.approx(amp, abs=1e-6)
        if amp > 0:
            assert h.std() > 0.1 * amp  # rough all over, not one spike
            assert (h > 0).any() and (h < 0).any()
        assert t["noise_amplitude"] == pytest.approx(amp)


# ---------------------------------------------------------------- spawn, goals, reachability


def _patch(hf: Heightfield, x: float, y: float, side: float) -> np.ndarray:
    res = hf.resolution
    xs = hf.origin[0] + np.arange(hf.shape[1]) * res
    ys = hf.origin[1] + np.arange(hf.shape[0]) * res
    ix = np.flatnonzero(np.abs(xs - x) < side / 2)
    iy = np.flatnonzero(np.abs(ys - y) < side / 2)
    assert len(ix) >= round(side / res) - 1 and len(iy) >= round(side / res) - 1
    return hf.heights[np.ix_(iy, ix)]


def test_spawn_and_goal_patches_flat(grid):
    hf, tiles, cfg = grid
    for t in tiles:
        spawn = _patch(hf, t["spawn_x"], t["spawn_y"], cfg.spawn_patch)
        assert np.ptp(spawn) < FLAT_TOL and spawn[0, 0] == pytest.approx(t["spawn_z"], abs=1e-6), t["type"]
        assert len(t["goals"]) == 4
        for g in t["goals"]:
            dist = math.hypot(g["x"] - t["spawn_x"], g["y"] - t["spawn_y"])
            assert 3.6 <= dist <= 3.9  # "about 3.7 m ahead"
            assert t["x_min"] < g["x"] < t["x_max"] and t["y_min"] < g["y"] < t["y_max"]
            patch = _patch(hf, g["x"], g["y"], cfg.goal_patch)
            assert np.ptp(patch) < FLAT_TOL and patch[0, 0] == pytest.approx(g["z"], abs=1e-6)
        assert t["spawn_yaw"] == 0.0 and t["goals"][0]["x"] > t["spawn_x"]  # facing goal 0


def reachable(h: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Cells reachable from ``start`` by straight moves of 1..STRIDE_CELLS cells with |dh| < STEP_BOUND."""
    reach = np.zeros(h.shape, dtype=bool)
    reach[start] = True
    while True:
        new = reach.copy()
        for s in range(1, STRIDE_CELLS + 1):
            ok_x = np.abs(h[:, s:] - h[:, :-s]) < STEP_BOUND  # [n, n-s] move between cells s apart in x
            ok_y = np.abs(h[s:, :] - h[:-s, :]) < STEP_BOUND
            new[:, s:] |= reach[:, :-s] & ok_x
            new[:, :-s] |= reach[:, s:] & ok_x
            new[s:, :] |= reach[:-s, :] & ok_y
            new[:-s, :] |= reach[s:, :] & ok_y
        if np.array_equal(new, reach):
            return reach
        reach = new


def _goal_reach(hf, t):
    h = tile_cells(hf, t)
    n = h.shape[0]
    reach = reachable(h, (n // 2, n // 2))
    out = []
    for g in t["goals"]:
        i = int((g["x"] - t["x_min"]) / 0.05)
        j = int((g["y"] - t["y_min"]) / 0.05)
        out.append(bool(reach[j, i]))
    return out


def test_easiest_row_goals_reachable(grid):
    hf, tiles, _ = grid
    for t in [t for t in tiles if t["row"] == 0]:
        assert all(_goal_reach(hf, t)), t["type"]


def test_hardest_row_blocks_the_same_search(grid):
    # the reachability check can fail: 0.23 m risers, 0.45 m platforms and 0.7 m gaps stop it
    hf, tiles, _ = grid
    for t in tiles_of(tiles, "up_stairs", (9,)) + tiles_of(tiles, "climb_up", (9,)) + \
            tiles_of(tiles, "gaps_crossing", (9,)) + tiles_of(tiles, "down_stairs", (9,)):
        assert not any(_goal_reach(hf, t)), t["type"]


# ---------------------------------------------------------------- files


def test_meshes_match_heightfield(grid, default_out):
    hf, tiles, _ = grid
    mesh = trimesh.load(default_out / "meshes" / "terrain.glb", force="mesh")
    ex, ey = hf.shape[1] * 0.05, hf.shape[0] * 0.05
    assert np.allclose(mesh.bounds[:, :2], [[-ex / 2, -ey / 2], [ex / 2, ey / 2]], atol=1e-4)
    v = mesh.vertices
    i = np.clip(np.rint((v[:, 0] - hf.origin[0]) / 0.05).astype(int), 0, hf.shape[1] - 1)
    j = np.clip(np.rint((v[:, 1] - hf.origin[1]) / 0.05).astype(int), 0, hf.shape[0] - 1)
    assert np.array_equal(v[:, 2].astype(np.float32), hf.heights[j, i])  # every vertex is a cell centre
    # the merged triangles tile the plane exactly once, all facing up
    tri = mesh.triangles
    cross_z = ((tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1])
               - (tri[:, 1, 1] - tri[:, 0, 1]) * (tri[:, 2, 0] - tri[:, 0, 0]))
    assert np.all(cross_z > 0)
    assert cross_z.sum() / 2 == pytest.approx(ex * ey, rel=1e-6)
    assert len(mesh.faces) < 0.25 * 2 * hf.shape[0] * hf.shape[1]  # coplanar runs were merged
    tile_files = sorted((default_out / "meshes" / "tiles").glob("*.glb"))
    assert len(tile_files) == len(tiles)
    t = next(t for t in tiles if t["type"] == "down_stairs" and t["row"] == 9)
    tm = trimesh.load(default_out / "meshes" / "tiles" / f"r09_c{t['col']:02d}_down_stairs.glb", force="mesh")
    assert np.allclose(tm.bounds, [[t["x_min"], t["y_min"], 0.0], [t["x_max"], t["y_max"], 1.84]], atol=1e-4)


def test_pictures_written(default_out):
    import matplotlib.image as mpimg

    for name in ("preview.png", "profiles.png"):
        img = mpimg.imread(default_out / name)
        assert img.ndim == 3 and img.shape[0] > 400 and img.shape[1] > 800
        assert img[..., :3].std() > 0.05  # not blank


def test_same_seed_same_bytes(default_out, tmp_path):
    again = _bake_to(tmp_path / "again", {})
    files = sorted(p.relative_to(default_out) for p in default_out.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file())
    assert len(files) == 5 + 90
    for rel in files:
        assert (default_out / rel).read_bytes() == (again / rel).read_bytes(), rel


def test_other_seed_other_terrain(tmp_path):
    small = {"num_rows": 2, "proportions": {"boxes": 1.0, "rough_ground": 1.0}, "num_cols": 2}
    a = Heightfield.load(_bake_to(tmp_path / "a", small) / "terrain.npz")
    b = Heightfield.load(_bake_to(tmp_path / "b", {**small, "seed": 1}) / "terrain.npz")
    assert a.shape == b.shape and not np.array_equal(a.heights, b.heights)


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize("params,field,words", [
    ({"tile_size": 0.0}, "tile_size", "> 0"),
    ({"tile_size": -8.0}, "tile_size", "> 0"),
    ({"resolution": 0.0}, "resolution", "> 0"),
    ({"border_width": -1.0}, "border_width", "> 0"),
    ({"num_rows": 0}, "num_rows", ">= 1"),
    ({"goal_patch": 0.0}, "goal_patch", "> 0"),
    ({"stairs": {"platform": -2.0}}, "stairs.platform", "> 0"),
    ({"boxes": {"size": [0.0, 1.0]}}, "boxes.size", "> 0"),
    ({"gaps": {"depth": [-0.4, 0.6]}}, "gaps.depth", "> 0"),
    ({"stairs": {"tread": 0.2}}, "stairs.tread", "G1 foot"),
    ({"platforms": {"tread": 0.15}}, "platforms.tread", "G1 foot"),
    ({"proportions": {t: 0.0 for t in TERRAIN_TYPES}}, "proportions", "sum"),
    ({"proportions": {"parkour_wall": 1.0}}, "proportions.parkour_wall", "unknown terrain type"),
    ({"resolution": 0.08}, "resolution", "too coarse"),
    ({"tile_size": 4.0}, "platforms.platform", "does not fit"),
    ({"stairs": {"riser": [0.2, 0.1]}}, "stairs.riser", "greater than max"),
    ({"rough": {"octaves": 0}}, "rough.octaves", ">= 1"),
    ({"tile_size": 8.02}, "tile_size", "cells"),
    ({"seed": "zero"}, "seed", "int"),
    ({"unknown_key": 1}, "unknown_key", "unknown key"),
])
def test_bad_input_names_the_field(params, field, words):
    with pytest.raises(ConfigError) as exc:
        build(TerrainGenConfig, params, "terrain_gen")
    msg = str(exc.value)
    assert msg.startswith(f"terrain_gen.{field}:"), msg
    assert words in msg, msg


def test_resolution_check_names_smallest_feature():
    with pytest.raises(ConfigError, match=r"gaps\.width = 0\.1 m"):
        build(TerrainGenConfig, {"resolution": 0.1, "tile_size": 8.0})
    # without gaps the 0.3 m obstacles are the smallest feature
    cfg = build(TerrainGenConfig, {"resolution": 0.1, "proportions": {"up_stairs": 1.0}, "num_cols": 1})
    assert cfg.resolution == 0.1


def test_bad_input_writes_nothing(tmp_path):
    from stages.terrain_gen.__main__ import main

    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main(["--out", str(out), "--set", "stairs.tread=0.1"])
    assert exc.value.code == 2 and not out.exists()


# ---------------------------------------------------------------- MuJoCo

SMOKE_PARAMS = {
    "num_rows": 2, "tile_size": 4.0, "border_width": 1.0,
    "platforms": {"platform": 1.0, "tread": 0.5}, "gaps": {"platform": 1.0},
    "boxes": {"size": [0.4, 0.8], "count": 8}, "obstacles": {"count": 25},
}
"""The smoke profile's params: 2 rows of 4 m tiles, every type."""


def test_hfield_in_mujoco_with_g1_standing_on_a_spawn(tmp_path):
    import mujoco

    from shared.g1 import DEFAULT_BASE_HEIGHT, build_mujoco_model
    from shared.g1.names import FOOT_SITES, KEYFRAME, TERRAIN_GEOM

    out = _bake_to(tmp_path / "smoke", SMOKE_PARAMS)
    hf = Heightfield.load(out / "terrain.npz")
    tiles = pq.read_table(out / "tiles.parquet").to_pylist()
    assert len(tiles) == 18
    model = build_mujoco_model(terrain=hf)
    hid = model.hfield(TERRAIN_GEOM).id
    assert (model.hfield_nrow[hid], model.hfield_ncol[hid]) == hf.shape
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)

    def ground_z(x: float, y: float) -> float:
        geomid = np.zeros(1, np.int32)
        dist = mujoco.mj_ray(model, data, np.array([x, y, 5.0]), np.array([0.0, 0.0, -1.0]),
                             np.array([1, 0, 0, 0, 0, 0], np.uint8), 1, -1, geomid)
        assert geomid[0] == model.geom(TERRAIN_GEOM).id
        return 5.0 - dist

    # the MuJoCo surface is the baked heightfield: spawn platforms above and below 0, and a pit floor
    for t in tiles:
        assert ground_z(t["spawn_x"], t["spawn_y"]) == pytest.approx(t["spawn_z"], abs=2e-3), t["type"]
    gaps = next(t for t in tiles if t["type"] == "gaps_crossing" and t["row"] == 1)
    pit_x = gaps["spawn_x"] + gaps["platform_width"] / 2 + gaps["gap_width"] / 2
    assert ground_z(pit_x, gaps["spawn_y"]) == pytest.approx(-gaps["gap_depth"], abs=2e-3)

    # the G1 stands on the sunken spawn platform of the hardest Up Stairs tile exactly as it does on a
    # flat floor (0.5 s of holding the default pose; with no policy it tips over after ~2 s on either)
    t = next(t for t in tiles if t["type"] == "up_stairs" and t["row"] == 1)
    assert t["spawn_z"] < -0.4

    def stand(model, x, y, z, steps=100):
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key(KEYFRAME).id)
        data.qpos[0:3] = [x, y, z + DEFAULT_BASE_HEIGHT]
        for _ in range(steps):
            mujoco.mj_step(model, data)
        return data

    data = stand(model, t["spawn_x"], t["spawn_y"], t["spawn_z"])
    flat = stand(build_mujoco_model(), 0.0, 0.0, 0.0)
    assert data.qpos[2] - t["spawn_z"] == pytest.approx(flat.qpos[2], abs=5e-3)
    assert data.qpos[2] - t["spawn_z"] > 0.65  # upright, not fallen through or into the pit walls
    for site in FOOT_SITES:
        foot = data.site(site).xpos
        assert abs(foot[2] - t["spawn_z"]) < 0.01, site  # on the surface, not through it
        assert math.hypot(foot[0] - t["spawn_x"], foot[1] - t["spawn_y"]) < 0.3
    terrain_id = model.geom(TERRAIN_GEOM).id
    touching = {model.body(model.geom_bodyid[c.geom2 if c.geom1 == terrain_id else c.geom1]).name
                for c in data.contact[:data.ncon] if terrain_id in (c.geom1, c.geom2)}
    assert touching == {"left_ankle_roll_link", "right_ankle_roll_link"}
