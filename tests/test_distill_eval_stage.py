"""The distill_eval stage: eval.parquet, tables (Wilson intervals), plots, MCAP, CLI and config errors."""

from __future__ import annotations

import json
import math

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch
from click.testing import CliRunner
from test_distill_eval_harness import QUIET, smoke_terrain  # noqa: F401  (fixture)

from shared.config import ConfigError, build
from shared.foxglove_mcap import read_messages
from shared.models import MLPActor, export_onnx
from shared.pipeline.context import StageContext
from shared.sim import EnvConfig, ParkourEnv
from stages.distill_eval import tables
from stages.distill_eval.__main__ import main as cli
from stages.distill_eval.config import DistillEvalConfig
from stages.distill_eval.stage import TERRAIN, TILES, run

torch.set_num_threads(1)


def test_wilson_matches_a_hand_computation() -> None:
    # 7 of 10, z = 1.96: centre (0.7 + 0.19208) / 1.38416 = 0.644492, half-width
    # 1.96 * sqrt(0.021 + 0.009604) / 1.38416 = 0.247718 -> [0.396774, 0.892210]
    lo, hi = tables.wilson(7, 10, z=1.96)
    assert lo == pytest.approx(0.396774, abs=1e-6) and hi == pytest.approx(0.892210, abs=1e-6)
    # 0 of 5: [0, z^2 / (n + z^2)] = [0, 3.8416 / 8.8416]
    lo, hi = tables.wilson(0, 5, z=1.96)
    assert lo == 0.0 and hi == pytest.approx(3.8416 / 8.8416, abs=1e-9)
    assert tables.wilson(5, 5, z=1.96) == pytest.approx((1 - 3.8416 / 8.8416, 1.0))
    m, lo, hi = tables.mean_interval([1.0, 2.0, 3.0])
    assert m == 2.0 and hi - m == pytest.approx(tables.Z95 * 1.0 / math.sqrt(3))
    # the speed after the goal is averaged over the episodes that arrived (NaN: never arrived)
    t = pa.table({"model": ["a"] * 4, "noise": ["clean"] * 4, "terrain_type": ["x", "x", "y", "y"],
                  "speed_after_goal": [0.2, math.nan, 0.6, 0.4]})
    rec = tables.speed_after_goal_table(t, ["a"], "clean", ["x", "y"])[0]
    assert rec["x"]["value"] == 0.2 and rec["x"]["n"] == 1 and rec["y"]["value"] == pytest.approx(0.5)
    assert rec["mean"]["n"] == 3 and rec["mean"]["value"] == pytest.approx(0.4)


@pytest.fixture(scope="module")
def train_run(tmp_path_factory, smoke_terrain):  # noqa: F811
    """A train run's folder with a freshly initialised small MLP actor: train_cfg.json, checkpoint, ONNX."""
    root = tmp_path_factory.mktemp("train")
    env_cfg = QUIET | {"num_envs": 1, "nthread": 1}
    env = ParkourEnv(build(EnvConfig, env_cfg))
    torch.manual_seed(0)
    actor = MLPActor(env.get_observations(), {"actor": ["policy", "depth"]}, "actor", 29, hidden_dims=[32, 32])
    (root / "checkpoints").mkdir()
    for it in (0, 2):  # the folder's newest checkpoint is picked
        torch.save({"actor_state_dict": actor.state_dict(), "iter": it}, root / "checkpoints" / f"model_{it}.pt")
    export_onnx(actor, root / "policy.onnx")
    cfg = {"stage": {"env": env_cfg, "model": {"actor": "mlp"}},
           "rsl_rl": {"actor": {"class_name": "shared.models.baselines:MLPActor", "hidden_dims": [32, 32],
                                "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 1.0,
                                                     "std_type": "scalar"}},
                      "obs_groups": {"actor": ["policy", "depth"]}}}
    (root / "train_cfg.json").write_text(json.dumps(cfg))
    return root


def test_stage_writes_every_output_reproducibly(tmp_path, train_run, smoke_terrain) -> None:  # noqa: F811
    params = {"policies": [{"path": str(train_run / "checkpoints"), "name": "mlp_pt"},
                           {"path": str(train_run / "policy.onnx"), "name": "mlp_onnx", "ablation": True}],
              "protocol": {"episodes": 2, "types": ["gaps_crossing", "up_stairs"], "episode_length_s": 1.0,
                           "num_envs": 8},
              "noise": ["clean", "train", "gaussian:0.1"], "record_episodes": 1, "record_s": 0.4, "video": False}
    cfg = build(DistillEvalConfig, params, "distill_eval")
    out = tmp_path / "out"
    ctx = StageContext.standalone("distill_eval", out, {TERRAIN: smoke_terrain["heightfield"],
                                                        TILES: smoke_terrain["tiles"]})
    run(cfg, ctx)
    t = pq.read_table(out / "eval.parquet")
    # 2 models x 3 settings x 2 types x 2 rows x 2 episodes
    assert t.num_rows == 2 * 3 * 2 * 2 * 2
    for col in ("model", "checkpoint_hash", "terrain_type", "row", "seed", "noise", "success", "goals_reached",
                "target_near_ratio", "tracking_vel", "distance", "progress", "time_to_goal", "speed_after_goal",
                "termination",
                "edge_contacts_per_step", "joint_limit_hits", "torque_limit_hits", "path_x"):
        assert col in t.column_names, col
    rows = t.to_pylist()
    assert {r["policy_file"] for r in rows if r["model"] == "mlp_pt"} == {"model_2.pt"}
    # the checkpoint and its ONNX export act alike: same episodes, metrics to float tolerance
    a = [r for r in rows if r["model"] == "mlp_pt"]
    b = [r for r in rows if r["model"] == "mlp_onnx"]
    for x, y in zip(a, b, strict=True):
        assert (x["terrain_type"], x["row"], x["noise"], x["termination"]) == (y["terrain_type"], y["row"], y["noise"],
                                                                                  y["termination"])
        assert x["distance"] == pytest.approx(y["distance"], abs=1e-3)
    md = (out / "tables.md").read_text()
    assert "## Table 1" in md and "| mlp_pt |" in md and "## Table 3" in md and "| mlp_onnx |" in md
    assert "gaussian:0.1" in md and "## Speed after the goal (m/s)" in md
    # tables.csv holds Wilson bounds recomputed from eval.parquet
    csv_rows = (out / "tables.csv").read_text().splitlines()
    line = next(r for r in csv_rows if r.startswith("table1_success,mlp_pt,gaps_crossing,"))
    sel = [r for r in a if r["noise"] == "train" and r["terrain_type"] == "gaps_crossing"]
    k, n = sum(r["success"] for r in sel), len(sel)
    lo, hi = tables.wilson(k, n)
    _, _, _, value, low, high, count = line.split(",")
    assert int(count) == n == 4 and float(value) == pytest.approx(100 * k / n)
    assert float(low) == pytest.approx(100 * lo, rel=1e-5) and float(high) == pytest.approx(100 * hi, rel=1e-5)
    # survival and progress per type, from the same episodes
    assert "## Survival (%) to the timeout per terrain type" in md and "## Progress toward the goal (m)" in md
    line = next(r for r in csv_rows if r.startswith("survival,mlp_pt,gaps_crossing,"))
    assert float(line.split(",")[3]) == pytest.approx(100 * sum(r["termination"] == "timeout" for r in sel) / len(sel))
    line = next(r for r in csv_rows if r.startswith("progress_m,mlp_pt,mean,"))
    train_rows = [r["progress"] for r in a if r["noise"] == "train"]
    assert float(line.split(",")[3]) == pytest.approx(sum(train_rows) / len(train_rows), rel=1e-5, abs=1e-6)
    # success by difficulty row, labelled with the row's difficulty (smoke: 2 rows, d 0 and 1)
    assert "## Success rate (%) per difficulty row (`train`): mlp_pt" in md and "| row 1 (d 1.00) |" in md
    line = next(r for r in csv_rows if r.startswith("row_success:mlp_pt,row 1 (d 1.00),gaps_crossing,"))
    sel1 = [r for r in sel if r["row"] == 1]
    _, _, _, value, _, _, count = line.split(",")
    assert int(count) == len(sel1) == 2 and float(value) == pytest.approx(100 * sum(r["success"] for r in sel1) / 2)
    for png in ("success_heatmap.png", "noise_sweep.png", "trajectories.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
    topics = {}
    for topic, _, msg in read_messages(out / "rollouts.mcap"):
        topics.setdefault(topic, msg)
    assert {"/env0/joint_states", "/env0/base", "/env0/depth", "/env0/goal", "/env1/tile"} <= set(topics)
    assert topics["/env0/depth"].width == 32 and topics["/env0/depth"].height == 18
    assert len(topics["/env0/joint_states"].joints) == 29
    assert (out / "video" / "SKIPPED.txt").exists()


def test_config_and_cli_errors_name_the_problem(tmp_path, train_run, smoke_terrain) -> None:  # noqa: F811
    with pytest.raises(ConfigError, match="noise: noise setting 'fog:1'"):
        build(DistillEvalConfig, {"noise": ["clean", "fog:1"]}, "distill_eval")
    with pytest.raises(ConfigError, match="table_noise: 'train' is not in noise"):
        build(DistillEvalConfig, {"noise": ["clean"]}, "distill_eval")
    terrain = tmp_path / "terrain"
    terrain.mkdir()
    for k in ("heightfield", "tiles"):
        src = smoke_terrain[k]
        (terrain / src.rsplit("/", 1)[1]).write_bytes(open(src, "rb").read())
    out = tmp_path / "cli_out"
    r = CliRunner().invoke(cli, ["--policy", str(tmp_path / "nope.pt"), "--out", str(out), "--terrain", str(terrain)])
    assert r.exit_code == 2 and "nope.pt: policy file does not exist" in r.output and not out.exists()
    r = CliRunner().invoke(cli, ["--policy", str(train_run / "policy.onnx"), "--out", str(out), "--terrain",
                                 str(terrain), "--types", "nowhere"])
    assert r.exit_code == 2 and "unknown terrain type(s) ['nowhere']" in r.output and not out.exists()
    assert not list(tmp_path.glob(".cli_out.*"))  # the temporary folder went away too
    r = CliRunner().invoke(cli, ["--policy", str(train_run / "policy.onnx"), "--out", str(out), "--terrain",
                                 str(terrain), "--types", "boxes", "--rows", "1", "--episodes", "1", "--episode-s",
                                 "0.3", "--noise", "clean", "--noise", "latency:60", "--no-video"])
    assert r.exit_code == 0, r.output
    t = pq.read_table(out / "eval.parquet")
    assert t.num_rows == 2 and set(t["noise"].to_pylist()) == {"clean", "latency:60"}
    assert set(t["terrain_type"].to_pylist()) == {"boxes"} and set(t["row"].to_pylist()) == {1}


def test_video_has_one_frame_per_two_steps_or_is_skipped_with_one_message(tmp_path, capsys) -> None:
    import cv2
    import numpy as np

    from stages.distill_eval.recording import gl_backend, write_video

    env = ParkourEnv(build(EnvConfig, QUIET | {"num_envs": 2, "nthread": 1}))
    qpos = np.stack([env.backend.state("qpos").numpy().copy() for _ in range(10)])  # [T, N, nq]
    qpos[:, 1, 0] += np.linspace(0, 1, 10)  # the second robot slides along x
    ok = write_video(env.model, qpos, tmp_path / "v.mp4")
    if gl_backend() is None:
        assert not ok and capsys.readouterr().out.count("no offscreen GL backend") == 1
        return
    assert ok
    cap = cv2.VideoCapture(str(tmp_path / "v.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 5
    good, frame = cap.read()
    assert good and frame.shape == (240, 640, 3) and frame.std() > 5  # not a blank picture


def test_bad_policy_files_are_refused_by_name(tmp_path, train_run) -> None:
    from shared.evaluation.policies import find_train_cfg, load_checkpoint_actor, load_train_cfg
    from stages.distill_eval.stage import resolve_policy_file

    bad = tmp_path / "run" / "checkpoints"
    bad.mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match="no model_<iteration>.pt checkpoint"):
        resolve_policy_file(bad)
    (bad / "model_3.pt").write_bytes(b"truncated")
    assert resolve_policy_file(bad) == bad / "model_3.pt"
    with pytest.raises(FileNotFoundError, match="no train_cfg.json next to it"):
        find_train_cfg(bad / "model_3.pt")
    (tmp_path / "run" / "train_cfg.json").write_text("{not json")
    with pytest.raises(ValueError, match="train_cfg.json: not valid JSON"):
        load_train_cfg(find_train_cfg(bad / "model_3.pt"))
    (tmp_path / "run" / "train_cfg.json").write_text(json.dumps({"stage": {}, "rsl_rl": {"actor": {}}}))
    with pytest.raises(ValueError, match="rsl_rl: missing key 'obs_groups'"):
        load_train_cfg(tmp_path / "run" / "train_cfg.json")
    cfg = load_train_cfg(train_run / "train_cfg.json")
    env = ParkourEnv(build(EnvConfig, QUIET | {"num_envs": 1, "nthread": 1}))
    with pytest.raises(ValueError, match="model_3.pt: not a loadable checkpoint"):
        load_checkpoint_actor(bad / "model_3.pt", cfg, env.get_observations(), 29)
    torch.save({"critic_state_dict": {}}, bad / "model_4.pt")
    with pytest.raises(ValueError, match="model_4.pt: no actor_state_dict"):
        load_checkpoint_actor(bad / "model_4.pt", cfg, env.get_observations(), 29)
    wrong = {"actor_state_dict": {"nope": torch.zeros(1)}}
    torch.save(wrong, bad / "model_5.pt")
    with pytest.raises(ValueError, match="actor_state_dict does not fit MLPActor"):
        load_checkpoint_actor(bad / "model_5.pt", cfg, env.get_observations(), 29)
    (tmp_path / "x.txt").write_text("x")
    with pytest.raises(ValueError, match="expected a .pt checkpoint or an .onnx export"):
        resolve_policy_file(tmp_path / "x.txt")


def test_render_model_crops_the_terrain_to_the_recorded_tiles(smoke_terrain) -> None:  # noqa: F811
    from shared.heightfield import Heightfield
    from shared.sim.tiles import load_tiles
    from stages.distill_eval.recording import render_model

    field = Heightfield.load(smoke_terrain["heightfield"])
    tiles = load_tiles(smoke_terrain["tiles"])
    env = ParkourEnv(build(EnvConfig, QUIET | {"num_envs": 1, "nthread": 1, "terrain": smoke_terrain}))
    pick = [int(tiles.grid[1, 0]), int(tiles.grid[1, 2])]  # two tiles of row 1
    m = render_model(field, tiles.bounds[pick].numpy(), margin=0.5)
    assert m.nq == env.model.nq and m.nv == env.model.nv  # the env's qpos replays on it
    ny, nx = int(m.hfield_nrow[0]), int(m.hfield_ncol[0])
    assert ny * nx < field.shape[0] * field.shape[1] / 2
    # it spans the picked tiles plus the margin, at the field's resolution
    b = tiles.bounds[pick].numpy()
    assert (nx - 1) * field.resolution >= b[:, 1].max() - b[:, 0].min() + 1.0 - 2 * field.resolution
    assert (ny - 1) * field.resolution >= b[:, 3].max() - b[:, 2].min() + 1.0 - 2 * field.resolution


def test_optional_row_whose_path_is_absent_is_skipped_and_a_required_one_is_an_error(tmp_path, capsys) -> None:
    from stages.distill_eval.stage import policy_rows

    teacher, direct = "artifacts/train/teacher/checkpoints", "artifacts/train/parkourformer/checkpoints"
    (tmp_path / teacher).mkdir(parents=True)
    (tmp_path / teacher / "model_4.pt").write_bytes(b"")
    rows = [{"path": teacher, "name": "teacher"}, {"path": direct, "name": "parkourformer (direct)", "optional": True}]
    cfg = build(DistillEvalConfig, {"policies": rows}, "distill_eval")
    # what the engine passes when train@parkourformer was never built: the optional dep is absent
    ctx = StageContext(name="distill_eval", out_dir=tmp_path / "out", repo_root=tmp_path,
                       deps={teacher: tmp_path / teacher}, absent={direct: "train@parkourformer"})
    assert [(s.name, f.name) for s, f in policy_rows(cfg, ctx)] == [("teacher", "model_4.pt")]
    assert capsys.readouterr().out == (f"parkourformer (direct): {direct} absent, row skipped; "
                                       "run `pipeline run --to train@parkourformer` to add it\n")
    # once present the row is evaluated, from the path the engine hashed
    (tmp_path / direct).mkdir(parents=True)
    (tmp_path / direct / "model_9.pt").write_bytes(b"")
    ctx.optional, ctx.absent = {direct: tmp_path / direct}, {}
    assert [f.name for _, f in policy_rows(cfg, ctx)] == ["model_4.pt", "model_9.pt"]
    # a row that is not optional on an absent optional dep is an error naming the path and the stage to run
    ctx.optional, ctx.absent = {}, {direct: "train@parkourformer"}
    required = build(DistillEvalConfig, {"policies": [rows[0], {"path": direct}]}, "distill_eval")
    with pytest.raises(FileNotFoundError, match=f"{direct} is absent .*--to train@parkourformer.*optional: true"):
        policy_rows(required, ctx)
    # so is an optional row whose path is not declared at all (a typo must not be skipped silently)
    typo = build(DistillEvalConfig, {"policies": [{"path": "artifacts/train/parkourfomer/checkpoints",
                                                   "optional": True}]}, "distill_eval")
    with pytest.raises(KeyError, match="parkourfomer/checkpoints', which is not among its deps or optional_deps"):
        policy_rows(typo, ctx)
    # a repo-relative or absolute optional row outside artifacts/ is skipped when the file is absent
    only_optional = build(DistillEvalConfig, {"policies": [{"path": str(tmp_path / "nope.onnx"), "optional": True}]},
                          "distill_eval")
    with pytest.raises(FileNotFoundError, match="every row is optional and absent"):
        policy_rows(only_optional, ctx)
    with pytest.raises(FileNotFoundError, match="nope.onnx: policy file does not exist"):
        policy_rows(build(DistillEvalConfig, {"policies": [{"path": str(tmp_path / "nope.onnx")}]}, "distill_eval"),
                    ctx)
