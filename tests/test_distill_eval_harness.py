"""The per-terrain evaluation harness (shared/evaluation): truth tests with scripted policies."""

from __future__ import annotations

import math
import warnings

import pytest
import torch
from scripted_policies import ScriptedWalker, ZeroPolicy
from smoke_terrain import bake_smoke_terrain

from shared.config import build
from shared.evaluation import Protocol, make_eval_env, parse_setting, rollout
from shared.evaluation.policies import OnnxPolicy, TorchPolicy
from shared.evaluation.protocol import UnreachableGoalWarning
from shared.models import ParkourFormerActor, export_onnx
from shared.sim import EnvConfig, ParkourEnv
from shared.sim.tiles import load_tiles

torch.set_num_threads(1)

QUIET = {"randomization": {k: False for k in ("friction", "base_mass", "base_com", "pd_gains", "joint_offsets",
                                              "pushes", "actuator_delay")} | {"reset_joint_pos": 0.0,
                                                                              "reset_base_vel": 0.0},
         "observations": {"noise": False}, "terrain": {"spawn_xy_noise": 0.0, "spawn_yaw_noise": 0.0}}


@pytest.fixture(scope="module")
def smoke_terrain(tmp_path_factory) -> dict:
    """terrain_gen's smoke terrain (2 rows: gaps 0.1 m and 0.7 m wide), heightfield and tiles only."""
    return bake_smoke_terrain(tmp_path_factory.mktemp("terrain"))


def _env_cfg(**terrain) -> dict:
    return QUIET | {"terrain": QUIET["terrain"] | terrain}


def test_walker_succeeds_on_flat_and_narrow_gaps_and_fails_on_wide_gaps(smoke_terrain) -> None:
    p = Protocol(episodes=2, episode_length_s=20.0, num_envs=4, types=("gaps_crossing",), goals=4)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnreachableGoalWarning)  # the 6.5 m loop fits in 20 s
        run = make_eval_env(_env_cfg(**smoke_terrain), p, {"level": 0.0}, nthread=1)
    recs = rollout(run.env, ScriptedWalker(run.env, speed=0.8), run.cells, p.episodes, p.seed)
    by_row = {r: [x for x in recs if x["row"] == r] for r in (0, 1)}
    widths = {0: 0.1, 1: 0.7}  # smoke gaps by row; the walker's sole spans 0.17 m
    assert widths[0] < 0.17 < widths[1]
    assert all(x["success"] and x["goals_reached"] == 4 and x["termination"] == "timeout" for x in by_row[0])
    assert all(5.0 < x["time_to_goal"] < 20.0 and x["distance"] > 7.0 for x in by_row[0])
    assert all(not x["success"] and x["goals_reached"] == 0 for x in by_row[1])
    assert all(x["termination"] in ("torso_contact", "tilt", "base_low") for x in by_row[1])
    assert all(math.isnan(x["time_to_goal"]) for x in by_row[1])
    # on the way out the robot hovers over its goal for the rest of the episode: near ratio ~ half
    assert all(0.3 < x["target_near_ratio"] < 0.7 for x in by_row[0])

    flat = make_eval_env(_env_cfg(), Protocol(episodes=1, episode_length_s=10.0, num_envs=4), {"level": 0.0}, 1)
    recs = rollout(flat.env, ScriptedWalker(flat.env), flat.cells, 1, 0)
    assert len(recs) == 4 and all(x["success"] for x in recs)
    assert {(x["terrain_type"], x["row"]) for x in recs} == {("flat_0", 0), ("flat_0", 1), ("flat_1", 0), ("flat_1", 1)}


def test_default_success_is_a_traversal_to_the_first_goal(smoke_terrain) -> None:
    p = Protocol(episodes=1, episode_length_s=5.0, num_envs=2, types=("gaps_crossing",))
    assert p.goals == 1
    run = make_eval_env(_env_cfg(**smoke_terrain), p, {"level": 0.0}, nthread=1)
    assert run.env.tiles.num_goals.tolist() == [1] * len(run.env.tiles.num_goals)
    recs = rollout(run.env, ScriptedWalker(run.env, speed=0.8), run.cells, 1, 0)
    row0 = [x for x in recs if x["row"] == 0]
    assert row0 and all(x["success"] and x["goals_reached"] == 1 and x["num_goals"] == 1 for x in row0)
    assert all(1.0 < x["time_to_goal"] < 5.0 for x in row0)  # 1.775 m at <= 0.8 m/s
    # progress: the goal is 1.775 m from the spawn, and the walker stops within the 0.4 m radius
    assert all(1.775 - 0.4 < x["progress"] <= 1.775 + 1e-3 for x in row0)
    row1 = [x for x in recs if x["row"] == 1]  # the wide gap: it falls in on the way
    assert row1 and all(not x["success"] and x["progress"] < 1.775 - 0.4 for x in row1)
    # the speed after the goal: ~0 for a walker that stops there, NaN for one that never arrived
    assert all(x["speed_after_goal"] < 0.1 for x in row0) and all(math.isnan(x["speed_after_goal"]) for x in row1)
    on = rollout(run.env, ScriptedWalker(run.env, speed=0.8, walk_on=True), run.cells, 1, 0)
    on0 = [x for x in on if x["row"] == 0]
    assert on0 and all(0.5 < x["speed_after_goal"] < 0.85 for x in on0), [x["speed_after_goal"] for x in on0]


def test_goal_paths_and_a_protocol_no_policy_could_meet_is_flagged(smoke_terrain) -> None:
    tiles = load_tiles(smoke_terrain["tiles"])
    assert int(tiles.num_goals.min()) == 4
    # spawn at the centre of a 4 m tile, goals 1.775 m out at +x, +y, -x, -y: legs 1.775 and 3 x 2.51 m
    legs = 1.775 + 3 * 1.775 * math.sqrt(2)
    path = tiles.min_goal_path(0.4)
    assert torch.allclose(path, torch.full_like(path, legs - 0.4 - 3 * 0.8), atol=1e-3)
    one = tiles.first_goals(1)
    assert torch.allclose(one.min_goal_path(0.4), torch.full_like(path, 1.775 - 0.4), atol=1e-3)
    assert torch.equal(one.goals[:, 0], tiles.goals[:, 0]) and torch.equal(one.goals[:, 3], tiles.goals[:, 0])
    assert torch.equal(tiles.first_goals(9).goals, tiles.goals)  # more than a tile has: all of its own
    # the 4-goal loop needs >= 6.5 m / 0.8 m/s = 8.1 s: in 5 s success is 0 by construction, and says so
    with pytest.warns(UnreachableGoalWarning, match=r"protocol.goals: 4 goal\(s\) on the gaps_crossing row 0 .* 6\.5 m"):
        make_eval_env(_env_cfg(**smoke_terrain), Protocol(episode_length_s=5.0, goals=4, types=("gaps_crossing",)),
                      {"level": 0.0}, 1)
    with pytest.raises(ValueError, match="goals: must be >= 1"):
        Protocol(goals=0)


def test_zero_policy_falls_and_scores_no_success() -> None:
    run = make_eval_env(_env_cfg(), Protocol(episodes=2, episode_length_s=5.0, num_envs=8), {"level": 0.0}, 1)
    recs = rollout(run.env, ZeroPolicy(), run.cells, 2, 0)
    assert len(recs) == 8
    assert not any(x["success"] for x in recs)
    assert all(x["termination"] in ("torso_contact", "tilt", "base_low") for x in recs)
    assert all(0.3 < x["duration_s"] < 3.0 for x in recs)  # it stands a moment, then tips over
    # the path: the spawn, a point at 10 Hz on the rollout's clock, the last position; the straight line
    # from its first to its last point is no longer than the path length summed at 50 Hz
    for x in recs:
        steps = round(x["duration_s"] / run.env.dt)
        assert len(x["path_x"]) == len(x["path_y"]) == 1 + steps // 5 + (steps % 5 > 0)
    for x in recs:
        chord = math.hypot(x["path_x"][-1] - x["path_x"][0], x["path_y"][-1] - x["path_y"][0])
        assert chord <= x["distance"] + 1e-4
        assert abs(x["progress"]) <= x["distance"] + 1e-4  # no nearer to the goal than the base moved


class _CountingZero(ZeroPolicy):
    """Zero actions; counts the observation rows it is asked for."""

    def __init__(self):
        self.rows = 0

    def __call__(self, obs) -> torch.Tensor:
        self.rows += obs["policy"].shape[0]
        return super().__call__(obs)


def test_episodes_stream_through_fewer_slots_with_the_same_outcomes() -> None:
    """12 episodes through 5 slots: each recorded once, in cell order, each the same episode as in 12 slots."""
    p = Protocol(episodes=3, episode_length_s=5.0, num_envs=5)
    wide = make_eval_env(_env_cfg(), Protocol(episodes=3, episode_length_s=5.0, num_envs=12), {"level": 0.0}, 1)
    narrow = make_eval_env(_env_cfg(), p, {"level": 0.0}, 1)
    assert wide.env.num_envs == 12 and narrow.env.num_envs == 5
    a = rollout(wide.env, ZeroPolicy(), wide.cells, 3, 0)
    counting = _CountingZero()
    b = rollout(narrow.env, counting, narrow.cells, 3, 0)
    assert len(a) == len(b) == 12
    key = lambda x: (x["terrain_type"], x["row"], x["episode"])  # noqa: E731
    assert [key(x) for x in b] == [key(x) for x in a] == [(c.type, c.row, e) for c in narrow.cells for e in range(3)]
    assert {x["env_slot"] for x in b} == set(range(5)) and max(x["start_step"] for x in b) > 0
    assert all(x["start_step"] == 0 for x in a)
    # a slot's later episodes start where its last one ended (the env's own reset, no idle step)
    for slot in range(5):
        mine = sorted((x for x in b if x["env_slot"] == slot), key=lambda x: x["start_step"])
        assert len(mine) >= 2
        for prev, nxt in zip(mine, mine[1:], strict=False):
            assert nxt["start_step"] == prev["start_step"] + round(prev["duration_s"] / narrow.env.dt)
    # no randomisation and the same spawn: an episode is the same wherever and whenever its slot runs it
    for x, y in zip(a, b, strict=True):
        assert x["termination"] == y["termination"] and x["duration_s"] == pytest.approx(y["duration_s"])
        assert x["distance"] == pytest.approx(y["distance"], abs=1e-4)
        assert x["progress"] == pytest.approx(y["progress"], abs=1e-4)
    # the policy is asked only for the slots with an episode running: one row per episode step, fewer
    # than the slots times the steps (the third round runs 2 of 5)
    assert counting.rows == sum(round(x["duration_s"] / narrow.env.dt) for x in b)
    assert counting.rows < 5 * max(x["start_step"] + round(x["duration_s"] / narrow.env.dt) for x in b)


def test_type_episodes_run_more_episodes_on_the_named_types(smoke_terrain) -> None:
    p = Protocol(episodes=1, type_episodes={"gaps_crossing": 3}, episode_length_s=1.0, num_envs=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnreachableGoalWarning)  # 1 s episodes on purpose
        run = make_eval_env(_env_cfg(**smoke_terrain), p, {"level": 0.0}, nthread=1)
    recs = rollout(run.env, ZeroPolicy(), run.cells, p.episodes, p.seed)
    per_cell = {(c.type, c.row): sum(1 for x in recs if (x["terrain_type"], x["row"]) == (c.type, c.row))
                for c in run.cells}
    assert all(k == (3 if t == "gaps_crossing" else 1) for (t, _), k in per_cell.items()), per_cell
    assert sum(per_cell.values()) == len(recs) > len(run.cells)
    with pytest.raises(ValueError, match=r"protocol.type_episodes: unknown terrain type\(s\) \['stairs'\]"):
        make_eval_env(_env_cfg(**smoke_terrain), Protocol(type_episodes={"stairs": 2}), {"level": 0.0}, 1)
    with pytest.raises(ValueError, match="type_episodes"):
        Protocol(type_episodes={"gaps_crossing": 0})


def _rollout_obs(env: ParkourEnv, steps: int) -> list:
    obs = env.reset()
    out = [obs.clone()]
    for _ in range(steps):
        obs, *_ = env.step(torch.full((env.num_envs, 29), 0.05))
        out.append(obs.clone())
    return out


# (edge artifacts need depth edges, which the flat grid has none of)
@pytest.mark.parametrize("setting", ["gaussian:0.05", "latency:100", "frozen:0.5", "stereo:0.05", "blur:2",
                                     "pose:1", "dropout:0.1"])
def test_a_noise_setting_changes_only_the_depth_input(setting) -> None:
    from shared.evaluation.protocol import eval_env_config

    p = Protocol(episode_length_s=5.0)
    clean = ParkourEnv(eval_env_config(_env_cfg(), p, parse_setting("clean").overrides, 2, 1))
    noisy = ParkourEnv(eval_env_config(_env_cfg(), p, parse_setting(setting).overrides, 2, 1))
    a, b = _rollout_obs(clean, 12), _rollout_obs(noisy, 12)
    for x, y in zip(a, b, strict=True):
        for group in ("policy", "critic", "amp", "height_scan"):
            assert torch.equal(x[group], y[group]), group
    assert torch.equal(clean.backend.state("qpos"), noisy.backend.state("qpos"))
    assert any(not torch.equal(x["depth"], y["depth"]) for x, y in zip(a, b, strict=True))


def test_latency_setting_shows_the_frame_from_k_steps_ago() -> None:
    from shared.evaluation.protocol import eval_env_config

    p = Protocol(episode_length_s=5.0)
    clean = ParkourEnv(eval_env_config(_env_cfg(), p, parse_setting("clean").overrides, 1, 1))
    late = ParkourEnv(eval_env_config(_env_cfg(), p, parse_setting("latency:100").overrides, 1, 1))
    assert late.depth_camera.frames.shape[1] == 5  # 100 ms = 5 frames at 50 Hz
    a, b = _rollout_obs(clean, 30), _rollout_obs(late, 30)
    # the robot falls, so the image changes every step; the late camera shows it 5 steps behind
    for t in range(5, 31):
        assert torch.allclose(b[t]["depth"], a[t - 5]["depth"], atol=1e-6), t
    assert not torch.allclose(a[30]["depth"], a[25]["depth"])


def test_noise_setting_names_are_checked() -> None:
    assert parse_setting("clean").overrides == {"level": 0.0}
    assert parse_setting("latency:150").overrides["latency_frames"] == 8
    s = parse_setting("gaussian:0.04")
    assert s.corruption == "gaussian" and s.strength == 0.04 and s.overrides["gaussian_std"] == 0.04
    assert s.overrides["dropout"] is False and s.overrides["latency"] is False
    with pytest.raises(ValueError, match="unknown corruption 'fog'"):
        parse_setting("fog:1")
    with pytest.raises(ValueError, match="strength 'x' is not a number"):
        parse_setting("blur:x")
    with pytest.raises(ValueError, match="expected clean, train"):
        parse_setting("noisy")


def test_evaluation_leaves_the_training_env_untouched() -> None:
    train = ParkourEnv(build(EnvConfig, _env_cfg() | {"num_envs": 4, "nthread": 1, "curriculum": {"max_init_level": 1}}))
    for _ in range(3):
        train.step(torch.zeros(4, 29))
    before = (train.level.clone(), train.metrics.totals.clone(), train.metrics.counts.clone(),
              train.episode_length_buf.clone(), train.generator.get_state().clone(), train.backend.state("qpos").clone())
    run = make_eval_env(_env_cfg(), Protocol(episodes=1, episode_length_s=2.0, num_envs=4), {"level": 0.0}, 1)
    recs = rollout(run.env, ZeroPolicy(), run.cells, 1, 0)
    assert len(recs) == 4 and run.env is not train
    after = (train.level, train.metrics.totals, train.metrics.counts, train.episode_length_buf,
             train.generator.get_state(), train.backend.state("qpos"))
    for x, y in zip(before, after, strict=True):
        assert torch.equal(x, y)
    assert not run.env.cfg.curriculum.enabled and run.env.cfg.commands.standing_fraction == 0.0
    # and the evaluation env's own rows stayed where the protocol put them
    assert sorted(zip(run.env.col.tolist(), run.env.level.tolist(), strict=True)) == [(0, 0), (0, 1), (1, 0), (1, 1)]


def test_torch_and_onnx_actions_agree(tmp_path) -> None:
    run = make_eval_env(_env_cfg(), Protocol(episodes=1, episode_length_s=2.0, num_envs=4), parse_setting(
        "train").overrides, 1)
    env = run.env
    obs = env.get_observations()
    torch.manual_seed(0)
    actor = ParkourFormerActor(obs, {"actor": ["policy", "depth"]}, "actor", 29)
    actor.update_normalization(obs)  # a non-trivial normaliser, which lives inside the ONNX graph
    export_onnx(actor, tmp_path / "policy.onnx")
    pt, ox = TorchPolicy(actor), OnnxPolicy(tmp_path / "policy.onnx")
    worst = 0.0
    for _ in range(10):
        a, b = pt(obs), ox(obs)
        assert a.shape == b.shape == (4, 29)
        worst = max(worst, float((a - b).abs().max()))
        obs, *_ = env.step(a)
    assert worst < 1e-5 and float(a.abs().max()) > 1e-3
    with pytest.raises(ValueError, match="not a loadable ONNX policy"):
        (tmp_path / "bad.onnx").write_bytes(b"nope")
        OnnxPolicy(tmp_path / "bad.onnx")


def test_the_train_setting_is_the_training_depth_pipeline() -> None:
    """Parity: the evaluation camera under ``train`` is training's camera config and image, draw for draw."""
    import dataclasses

    from shared.evaluation.protocol import eval_env_config

    train_cfg = _env_cfg() | {"num_envs": 2, "nthread": 1}  # the training noise models at their defaults
    train = ParkourEnv(build(EnvConfig, train_cfg))
    ev = ParkourEnv(eval_env_config(train_cfg, Protocol(), parse_setting("train").overrides, 2, 1))
    a, b = dataclasses.asdict(train.cfg.depth), dataclasses.asdict(ev.cfg.depth)
    assert b["noise"].pop("own_generator") and not a["noise"].pop("own_generator")
    assert a == b and not ev.depth_camera.post
    cam_pos = train.backend.derived("cam_xpos")[:, train.cam_id].clone()
    cam_mat = train.backend.derived("cam_xmat")[:, train.cam_id].clone()
    cam_pos[1, 2] -= 0.3  # a lower camera sees the ground closer: a different image per env
    tc, ec = train.depth_camera, ev.depth_camera
    for k in ("jitter_pos", "jitter_rot", "delayed", "previous"):
        setattr(ec, k, getattr(tc, k).clone())
    ec.generator.set_state(tc.generator.get_state())
    x, y = tc.render(cam_pos, cam_mat), ec.render(cam_pos, cam_mat)
    assert torch.equal(x, y) and not torch.equal(x[0], x[1])
    clean = ParkourEnv(eval_env_config(train_cfg, Protocol(), parse_setting("clean").overrides, 2, 1))
    assert not torch.equal(clean.depth_camera.render(cam_pos, cam_mat), x)  # the training noise is on
