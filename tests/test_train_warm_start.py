"""The behaviour-cloning warm start: kinematic replay of reference clips, its labels, and the fit."""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from shared import policy_obs as pobs
from shared.config import ConfigError, build
from shared.g1 import DEFAULT_JOINT_POS
from shared.sim import EnvConfig, ParkourEnv
from shared.sim.reference_init import ReferenceStates
from stages.train.config import TrainConfig, WarmStartConfig
from stages.train.warm_start import ReferenceReplay, clip_commands, expert_action, warm_start

QUIET = {"randomization": {k: False for k in ("friction", "base_mass", "base_com", "pd_gains", "joint_offsets",
                                              "pushes", "actuator_delay")} | {"reset_joint_pos": 0.0,
                                                                              "reset_base_vel": 0.0},
         "observations": {"noise": False}, "depth": {"noise": {"level": 0.0}},
         "terrain": {"spawn_xy_noise": 0.0, "spawn_yaw_noise": 0.0}, "commands": {"standing_fraction": 0.0}}
FPS = 50.0


def _motions(path, clips: list[tuple[str, int, float]]) -> None:
    """motions.parquet of clips (kind, frames, forward speed): a 1 Hz joint sine, the root walking along +x
    from heading 0.3 rad (so the layout from the spawn must turn it)."""
    rows: dict[str, list] = {k: [] for k in ("clip", "clip_index", "root_pos", "root_quat_wxyz", "joint_pos",
                                             "joint_vel", "base_lin_vel", "base_ang_vel")}
    meta = []
    for ci, (kind, frames, speed) in enumerate(clips):
        t = np.arange(frames) / FPS
        yaw = 0.3
        for k in range(frames):
            phase = 2 * math.pi * t[k]
            rows["clip"].append(f"{kind}_{ci}")
            rows["clip_index"].append(ci)
            rows["root_pos"].append([speed * t[k] * math.cos(yaw), speed * t[k] * math.sin(yaw), 0.78])
            rows["root_quat_wxyz"].append([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
            rows["joint_pos"].append((np.asarray(DEFAULT_JOINT_POS) + 0.2 * math.sin(phase)).tolist())
            rows["joint_vel"].append([0.2 * 2 * math.pi * math.cos(phase)] * 29)
            rows["base_lin_vel"].append([speed, 0.0, 0.0])
            rows["base_ang_vel"].append([0.0, 0.0, 0.0])
        meta.append({"clip_index": ci, "clip": f"{kind}_{ci}", "kind": kind, "frames": frames})
    table = pa.table(rows).replace_schema_metadata({"fps": str(FPS), "clips": json.dumps(meta)})
    pq.write_table(table, path)


def _env(n: int, **over) -> ParkourEnv:
    cfg = dict(QUIET, num_envs=n, nthread=2) | over
    return ParkourEnv(build(EnvConfig, cfg))


def test_window_starts_stay_inside_one_clip_of_the_asked_kinds(tmp_path) -> None:
    _motions(tmp_path / "m.parquet", [("walk", 30, 0.5), ("jog", 40, 1.5), ("walk", 20, 0.6)])
    ref = ReferenceStates(tmp_path / "m.parquet")
    starts = ref.window_starts(10, ("walk",))
    expected = list(range(0, 21)) + list(range(70, 81))  # clip 0: frames 0..29, clip 2: frames 70..89
    assert starts.tolist() == expected
    assert ref.kind[35] == "jog" and ref.fps == FPS
    with pytest.raises(ValueError, match=r"no 50-frame window in clips of kinds \['walk'\]"):
        ref.window_starts(50, ("walk",))


def test_clip_commands_average_inside_each_clip(tmp_path) -> None:
    _motions(tmp_path / "m.parquet", [("walk", 30, 0.5), ("walk", 30, 1.0)])
    cmd = clip_commands(ReferenceStates(tmp_path / "m.parquet"), window=50)
    # each clip's constant speed, never mixed with the neighbour's across the clip boundary
    assert torch.allclose(cmd[:30, 0], torch.full((30,), 0.5)) and torch.allclose(cmd[30:, 0], torch.full((30,), 1.0))
    assert torch.allclose(cmd[:, 1:], torch.zeros(60, 2))


def test_replay_reference_puts_the_env_in_the_reference_frame(tmp_path) -> None:
    _motions(tmp_path / "m.parquet", [("walk", 60, 0.5)])
    ref = ReferenceStates(tmp_path / "m.parquet")
    env = _env(2)
    frames, origins = torch.tensor([10, 30]), torch.tensor([0, 30])
    command = torch.tensor([[0.5, 0.0, 0.0], [0.4, 0.1, 0.2]])
    action = torch.randn(2, 29)
    obs = env.replay_reference(ref, frames, origins, command, action, torch.tensor([True, True]))
    qpos = env.backend.state("qpos").float()
    assert torch.allclose(qpos[:, 7:], ref.joint_pos[frames], atol=1e-5)
    # laid out from the spawn: env 1 is at its origin frame, env 0 walked 10 frames (0.1 m) along its spawn heading
    spawn = env.tiles.spawn[env.tile]
    assert torch.allclose(qpos[1, :2], spawn[1, :2], atol=1e-5)
    step = qpos[0, :2] - spawn[0, :2]
    assert abs(float(step.norm()) - 0.5 * 10 / FPS) < 1e-4
    assert abs(math.atan2(float(step[1]), float(step[0])) - float(spawn[0, 3])) < 1e-3
    newest = obs["policy"].view(2, pobs.HISTORY, pobs.OBS_DIM)
    sl = pobs.SLICES
    jp = (ref.joint_pos[frames] - torch.as_tensor(DEFAULT_JOINT_POS, dtype=torch.float32)) * pobs.SCALES["joint_pos"]
    assert torch.allclose(newest[:, -1, sl["joint_pos"]], jp, atol=1e-5)
    assert torch.allclose(newest[:, -1, sl["velocity_command"]], command * pobs.SCALES["velocity_command"], atol=1e-6)
    assert torch.allclose(newest[:, -1, sl["last_action"]], action * pobs.SCALES["last_action"], atol=1e-6)
    assert torch.allclose(newest[:, 0], newest[:, -1])  # a fresh start fills the history
    # the next frame without a fresh start shifts the history by one
    obs2 = env.replay_reference(ref, frames + 1, origins, command, action, torch.tensor([False, False]))
    h2 = obs2["policy"].view(2, pobs.HISTORY, pobs.OBS_DIM)
    assert torch.allclose(h2[:, -2], newest[:, -1]) and not torch.allclose(h2[:, -1], newest[:, -1])
    with pytest.raises(ValueError, match="replay_reference: expected"):
        env.replay_reference(ref, frames[:1], origins, command, action, torch.tensor([True, True]))


def test_expert_action_is_the_pd_target_of_the_next_frame_through_the_encoder_offsets(tmp_path) -> None:
    _motions(tmp_path / "m.parquet", [("walk", 20, 0.5)])
    ref = ReferenceStates(tmp_path / "m.parquet")
    env = _env(2)
    env.joint_offsets[:] = torch.linspace(-0.1, 0.1, 29)
    f = torch.tensor([3, 8])
    a = expert_action(ref, f, env)
    target = env.default_joint_pos - env.joint_offsets + a * env.action_scale  # what env.step sends the PD
    assert torch.allclose(target, ref.joint_pos[f], atol=1e-5)


def test_replay_jumps_to_a_new_window_at_its_end(tmp_path) -> None:
    _motions(tmp_path / "m.parquet", [("walk", 40, 0.5), ("jog", 40, 1.5)])
    ref = ReferenceStates(tmp_path / "m.parquet")
    env = _env(3)
    cfg = WarmStartConfig(enabled=True, kinds=("walk",), window_s=0.2)  # 10 frames
    replay = ReferenceReplay(ref, env, cfg, torch.Generator().manual_seed(0))
    seen_fresh = torch.zeros(3, dtype=torch.bool)
    for _ in range(25):
        f = replay.origin + replay.offset
        assert (f < 40).all() and (f + 3 < 40).all(), "left the walk clip"
        _, label, future = replay.step()
        assert label.shape == (3, 29) and future.shape == (3, 2, 67)
        seen_fresh |= replay.fresh
    assert seen_fresh.all()  # every env jumped at least once in 25 frames of 10-frame windows


def test_warm_start_fits_the_reference_actions(tmp_path) -> None:
    from shared.models.baselines import MLPActor

    _motions(tmp_path / "m.parquet", [("walk", 120, 0.5)])
    ref = ReferenceStates(tmp_path / "m.parquet")
    env = _env(16)
    cfg = build(TrainConfig, {}, "train")
    tc = cfg.rsl_rl_cfg("x", "cpu")
    kw = {k: v for k, v in tc["actor"].items() if k != "class_name"}
    torch.manual_seed(0)
    actor = MLPActor(env.get_observations(), tc["obs_groups"], "actor", 29, hidden_dims=[64, 64], **kw)
    before = [p.detach().clone() for p in actor.parameters()]
    out = warm_start(actor, env, ref, WarmStartConfig(enabled=True, kinds=("walk",), num_envs=16, steps=150,
                                                      learning_rate=1e-3))
    assert out["warm_start_samples"] == 150 * 16
    assert out["warm_start_action_mse_last"] < 0.2 * out["warm_start_action_mse_first"], out
    assert any(not torch.equal(a, b) for a, b in zip(before, actor.parameters(), strict=True))


def test_warm_start_config_errors_name_the_field() -> None:
    with pytest.raises(ConfigError, match="warm_start.window_s"):
        build(TrainConfig, {"warm_start": {"window_s": 0.0}}, "train")
