"""Tests of the batched G1 parkour env (shared/sim)."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch
from rsl_rl.env import VecEnv

from shared import amp_state as amp
from shared import policy_obs as pobs
from shared.config import ConfigError, build
from shared.g1 import DEFAULT_BASE_HEIGHT, DEFAULT_JOINT_POS, JOINT_INDEX
from shared.g1.mujoco_model import FRICTION_CONES, build_mujoco_spec
from shared.heightfield import Heightfield
from shared.sim import EnvConfig, ParkourEnv, commands, curriculum, rewards
from shared.sim.config import RewardConfig
from shared.sim.rotations import yaw_of
from shared.sim.state import MdpState
from shared.sim.tiles import TileTable, load_tiles

torch.set_num_threads(1)

QUIET = {"randomization": {k: False for k in ("friction", "base_mass", "base_com", "pd_gains", "joint_offsets",
                                              "pushes", "actuator_delay")} | {"reset_joint_pos": 0.0,
                                                                              "reset_base_vel": 0.0},
         "observations": {"noise": False}, "depth": {"noise": {"level": 0.0}},
         "terrain": {"spawn_xy_noise": 0.0, "spawn_yaw_noise": 0.0}, "commands": {"standing_fraction": 0.0}}


def make_env(n: int = 4, **over) -> ParkourEnv:
    cfg = dict(QUIET, num_envs=n, nthread=2)
    for k, v in over.items():
        cfg[k] = (cfg.get(k, {}) | v) if isinstance(v, dict) else v
    return ParkourEnv(build(EnvConfig, cfg))


@pytest.fixture(scope="module")
def env4() -> ParkourEnv:
    return make_env(4)


def test_vecenv_interface_and_obs_dims(env4: ParkourEnv) -> None:
    env = env4
    assert isinstance(env, VecEnv)
    assert env.num_envs == 4 and env.num_actions == 29 and env.max_episode_length == 1000
    assert env.episode_length_buf.shape == (4,) and env.device == torch.device("cpu") and env.cfg is not None
    obs = env.get_observations()
    assert obs["policy"].shape == (4, 8 * 96) and obs["critic"].shape == (4, 99)
    assert obs["amp"].shape == (4, 8 * 67) and obs["depth"].shape == (4, 1, 18, 32)
    assert obs["height_scan"].shape == (4, 17 * 11)
    assert all(v.dtype == torch.float32 for v in obs.values())
    obs, rew, dones, extras = env.step(torch.zeros(4, 29))
    assert rew.shape == (4,) and dones.shape == (4,) and dones.dtype == torch.bool
    assert extras["time_outs"].shape == (4,) and extras["time_outs"].dtype == torch.bool
    assert isinstance(extras["log"], dict) and extras["amp_terminal"].shape == (4, 67)
    alive = ~dones
    # the terminal AMP state equals the newest AMP frame for envs that did not reset
    assert torch.allclose(extras["amp_terminal"][alive], obs["amp"][alive, -67:])
    assert 0.0 <= float(obs["depth"].min()) and float(obs["depth"].max()) <= 1.0
    # the critic's noise-free o_t is the policy's newest frame (env4 has no observation noise)
    assert torch.equal(obs["critic"][:, :96], obs["policy"][:, -96:])
    # the episode sums of the weighted terms: one per nonzero weight, all finite
    weights = {k for k, w in env.cfg.rewards.weights().items() if w != 0.0}
    assert set(env.reward_sums) == weights and all(torch.isfinite(v).all() for v in env.reward_sums.values())
    # the kernels were compiled at construction for the argument types the steps pass (no JIT in a step)
    from shared.sim.depth_image import process_depth
    from shared.sim.raycast import cast_depth

    assert len(cast_depth.signatures) == 1 and len(process_depth.signatures) == 1


def test_critic_frame_is_noise_free_under_observation_noise() -> None:
    from shared.sim import observations

    env = make_env(2, observations={"noise": True})
    obs, _, dones, _ = env.step(torch.zeros(2, 29))
    assert not dones.any()
    assert torch.equal(obs["critic"], observations.critic_frame(env.last_state))
    assert not torch.allclose(obs["critic"][:, :96], obs["policy"][:, -96:])  # the policy's frame is noisy


def test_obs_order_matches_paper(env4: ParkourEnv) -> None:
    env = env4
    a = torch.full((4, 29), 0.1)
    obs, *_ = env.step(a)
    frame = obs["policy"][:, -96:]  # newest frame of the history (oldest first)
    s = env._read_state()
    sl = pobs.SLICES
    assert list(sl) == ["base_ang_vel", "projected_gravity", "velocity_command", "joint_pos", "joint_vel", "last_action"]
    assert torch.allclose(frame[:, sl["base_ang_vel"]], s.base_ang_vel * 0.25, atol=1e-5)
    assert torch.allclose(frame[:, sl["projected_gravity"]], s.projected_gravity, atol=1e-6)
    assert torch.allclose(frame[:, sl["velocity_command"]], env.command, atol=1e-6)
    assert torch.allclose(frame[:, sl["joint_pos"]], s.joint_pos - torch.as_tensor(DEFAULT_JOINT_POS, dtype=torch.float32),
                          atol=1e-5)
    assert torch.allclose(frame[:, sl["joint_vel"]], s.joint_vel * 0.05, atol=1e-5)
    assert torch.allclose(frame[:, sl["last_action"]], a, atol=1e-6)
    assert torch.allclose(obs["critic"][:, :96], frame, atol=1e-6)
    assert torch.allclose(obs["critic"][:, 96:], s.base_lin_vel, atol=1e-6)
    parts = amp.split(obs["amp"][:, -67:])
    assert torch.allclose(parts["projected_gravity"], s.projected_gravity, atol=1e-6)
    assert torch.allclose(parts["joint_vel"], s.joint_vel * amp.JOINT_VEL_SCALE, atol=1e-5)
    assert torch.allclose(parts["base_lin_vel"], s.base_lin_vel, atol=1e-6)
    assert torch.allclose(obs["policy"][:, -2 * 96:-96], env.policy_history.buf[:, -2])  # previous frame before


def test_default_pose_zero_action_falls_and_terminates() -> None:
    """Pure PD at the default pose cannot stand: the derived 10 Hz gains give each ankle 28.5 N*m/rad,
    2 x 28.5 = 57 N*m/rad against m*g*h ~ 206 N*m/rad of the body over the ankles, so the robot tips over
    in ~1.5 s (physics, not a bug). The env must end that episode as a termination, not a time-out."""
    env = make_env(2, terminations={"torso_contact": False})  # left: tilt, height (and bounds, out of reach)
    ended_at = torch.zeros(2, dtype=torch.long)
    for step in range(1, 151):  # 3 s at 50 Hz
        _, _, dones, extras = env.step(torch.zeros(2, 29))
        assert not extras["time_outs"].any() and extras["log"]["/env/unstable_resets"] == 0.0
        assert extras["log"]["/env/terminated"] == float(dones.float().mean())
        ended_at = torch.where(dones & (ended_at == 0), torch.full_like(ended_at, step), ended_at)
    assert (ended_at > 0).all(), "still standing after 3 s with zero action"
    assert (ended_at > 25).all(), ended_at  # it does stand for a moment


def test_joint_limit_termination_matches_the_runtime_trip() -> None:
    """With ``terminations.joint_limit_ratio`` an encoder reading past the range x ratio ends the episode
    (the deploy runtime damps there); without it the same reading does not; the ratio must be >= 1."""
    from shared.g1 import JOINT_LOWER, JOINT_UPPER
    from shared.sim import terminations

    lo, hi = torch.tensor([-1.0, 0.0]), torch.tensor([1.0, 2.0])
    q = torch.tensor([[0.0, 1.0], [1.01, 1.0], [0.0, -0.01]])
    assert terminations.joint_out_of_range(q, lo, hi).tolist() == [False, True, True]
    j = JOINT_INDEX["left_ankle_roll_joint"]
    half = (JOINT_UPPER[j] - JOINT_LOWER[j]) / 2
    for ratio, ends in ((1.05, True), (None, False)):
        env = make_env(2, terminations={"joint_limit_ratio": ratio})
        # env 0's encoder reads 0.5 x half past the upper limit of its ankle roll: a calibration offset
        env.joint_offsets[0, j] = float(JOINT_UPPER[j] - env.default_joint_pos[j] + 0.5 * half)
        _, _, dones, extras = env.step(torch.zeros(2, 29))
        assert dones.tolist() == [ends, False], ratio
        assert ("/env/joint_limit_terminated" in extras["log"]) == ends
        if ends:
            assert float(extras["log"]["/env/joint_limit_terminated"]) == 0.5
    with pytest.raises(ConfigError, match="joint_limit_ratio"):
        build(EnvConfig, {"terminations": {"joint_limit_ratio": 0.9}})


def _balance_actions(obs: torch.Tensor, action_scale: torch.Tensor, frame_dim: int = pobs.OBS_DIM) -> torch.Tensor:
    """A hand-written stance controller that reads only the policy observation [N, 8*96] (8 x ``frame_dim``).

    From the newest frame: the base pitch / lateral lean from projected gravity, and the ankle and
    hip joint positions relative to the default pose. Ankle targets push against the ankles' own
    deflection (a virtual stiffness above m*g*h) and against the lean; hip pitch targets level the
    pelvis. Returned as actions [N, 29] (target offset / action scale).
    """
    j, sl = JOINT_INDEX, pobs.SLICES
    frame = obs[:, -frame_dim:]
    g = frame[:, sl["projected_gravity"]] / pobs.SCALES["projected_gravity"]
    q = frame[:, sl["joint_pos"]] / pobs.SCALES["joint_pos"]
    pitch = torch.atan2(g[:, 0], -g[:, 2])  # > 0: leaning forward (nose down)
    left = torch.atan2(g[:, 1], -g[:, 2])  # > 0: leaning to the left
    offset = torch.zeros_like(q)
    for side in ("left", "right"):
        ap, ar, hp = (j[f"{side}_{name}_joint"] for name in ("ankle_pitch", "ankle_roll", "hip_pitch"))
        offset[:, ap] = -4.0 * q[:, ap] + 6.0 * pitch
        offset[:, ar] = -4.0 * q[:, ar] - 4.0 * left
        offset[:, hp] = 2.0 * pitch
    return offset / action_scale


def _lift_left_actions(action_scale: torch.Tensor) -> torch.Tensor:
    """[29] actions that flex the left hip and knee (added to the stance controller: the left foot lifts)."""
    off = torch.zeros(29)
    off[JOINT_INDEX["left_hip_pitch_joint"]], off[JOINT_INDEX["left_knee_joint"]] = -0.8, 1.2
    return off / action_scale


def test_balance_feedback_from_policy_obs_stands_5s() -> None:
    """The zero-action fall above is caught by feedback computed from obs["policy"] alone and sent
    through env.step: this checks the action pipeline (delta x scale around the default pose), the
    signs of projected gravity and joint positions in the observation, and that a standing robot
    is not terminated."""
    env = make_env(2)
    obs = env.get_observations()
    z, tilt = [], []
    for _ in range(250):  # 5 s at 50 Hz
        obs, _, dones, _ = env.step(_balance_actions(obs["policy"], env.action_scale))
        assert not dones.any(), f"terminated at step {len(z)}"
        s = env._read_state()
        z.append(s.base_pos[:, 2])
        tilt.append(torch.acos(-s.projected_gravity[:, 2]))
    assert float(torch.stack(z).min()) > 0.7 and float(torch.stack(tilt).max()) < 0.15
    drift = (env.backend.state("qpos")[:, :2].float() - env.spawn_xy).norm(dim=-1)
    assert float(drift.max()) < 0.15
    # the same controller with the gravity signs flipped falls: the test can tell a sign error
    env = make_env(2)
    obs = env.get_observations()
    for _ in range(250):
        o = obs["policy"].clone().view(2, pobs.HISTORY, pobs.OBS_DIM)
        o[..., pobs.SLICES["projected_gravity"]] *= torch.tensor([-1.0, -1.0, 1.0])
        obs, _, dones, _ = env.step(_balance_actions(o.view(2, -1), env.action_scale))
        if dones.any():
            break
    assert dones.any()


def test_pyramidal_friction_cone_stands_like_the_elliptic() -> None:
    """env.friction_cone reaches the model, and the balance loop above under MuJoCo's pyramidal cone
    stands as it does under the elliptic one: other contact forces (a different base path), the same
    stance within millimetres. A bad name is refused naming the field."""
    paths = {}
    for cone in ("elliptic", "pyramidal"):
        env = make_env(2, friction_cone=cone)
        assert env.model.opt.cone == FRICTION_CONES[cone]
        obs, xyz = env.get_observations(), []
        for _ in range(250):
            obs, _, dones, _ = env.step(_balance_actions(obs["policy"], env.action_scale))
            assert not dones.any(), f"{cone}: terminated at step {len(xyz)}"
            xyz.append(env.backend.state("qpos")[:, :3].clone())
        paths[cone] = torch.stack(xyz)  # [T, 2, 3]
    gap = (paths["pyramidal"] - paths["elliptic"]).abs().amax(dim=(0, 1))  # [3] x, y, z
    # measured: 6.4 mm in x (the feet slip differently), 0.06 mm in y, 2.0 mm in z over the 5 s
    assert 1e-7 < float(gap.max()) and float(gap[:2].max()) < 0.015 and float(gap[2]) < 0.005, gap.tolist()
    with pytest.raises(ConfigError, match="friction_cone"):
        build(EnvConfig, {"friction_cone": "conical"})
    with pytest.raises(ValueError, match="friction_cone"):
        build_mujoco_spec(friction_cone="conical")


def test_each_env_spawns_on_its_own_tile() -> None:
    env = make_env(8, terrain={"flat_rows": 2, "flat_cols": 4, "spawn_xy_noise": 0.1, "spawn_yaw_noise": 0.3},
                   curriculum={"max_init_level": 1})
    xy = env.backend.state("qpos")[:, :2].float()
    tile = env.tile
    assert torch.equal(tile, env.tiles.grid[env.level, env.col])
    b = env.tiles.bounds[tile]
    inside = (xy[:, 0] > b[:, 0]) & (xy[:, 0] < b[:, 1]) & (xy[:, 1] > b[:, 2]) & (xy[:, 1] < b[:, 3])
    assert inside.all()
    assert ((xy - env.tiles.spawn[tile, :2]).abs() <= 0.1 + 1e-5).all()
    assert len(set(env.col.tolist())) == 4  # envs are spread over the type columns


def _state(n: int = 3, **over) -> MdpState:
    z = lambda *s: torch.zeros(n, *s)  # noqa: E731
    base = dict(base_pos=torch.tensor([[0.0, 0, DEFAULT_BASE_HEIGHT]]).repeat(n, 1),
                base_quat=torch.tensor([[1.0, 0, 0, 0]]).repeat(n, 1), base_lin_vel=z(3),
                base_ang_vel=z(3), projected_gravity=torch.tensor([[0.0, 0, -1]]).repeat(n, 1), joint_pos=z(29),
                joint_pos_rel=z(29), joint_pos_obs_rel=z(29), joint_vel=z(29), joint_acc=z(29), torques=z(29),
                action=z(29), last_action=z(29), command=z(3), foot_contact=torch.ones(n, 2, dtype=torch.bool),
                foot_first_contact=torch.zeros(n, 2, dtype=torch.bool), foot_air_time=z(2), foot_mode_time=z(2),
                heading_rate=z(), foot_vel_xy=z(2, 2), foot_height=torch.full((n, 2), 0.04), gait_phase=torch.full((n,), 0.3), contact_force=z(31),
                terrain_height=z(), standing=torch.zeros(n, dtype=torch.bool),
                moving=torch.ones(n, dtype=torch.bool), goal_heading_error=z(), goal_velocity=z(), goal_speed=z())
    return MdpState(**(base | over))


def test_sign_of_every_reward_term() -> None:
    """Each term is active in a state made for it, with its sign, and silent in the quiet state."""
    from shared.sim.rewards import ARM_JOINTS, HIP_DEVIATION_JOINTS, WAIST_JOINTS

    cfg = RewardConfig()
    n = 3
    extra = {"terminated": torch.zeros(n, dtype=torch.bool), "soft_lower": -torch.ones(29), "soft_upper": torch.ones(29),
             "undesired_bodies": torch.tensor([5, 6]), "contact_threshold": 1.0, "stance_fraction": 0.55}
    fell = extra | {"terminated": torch.ones(n, dtype=torch.bool)}
    rows = lambda *v: torch.tensor([list(v)]).repeat(n, 1)  # noqa: E731

    def dev(idx):
        q = torch.zeros(n, 29)
        q[:, idx] = 0.3
        return q

    single = torch.tensor([[True, False]]).repeat(n, 1)
    on = {  # a state (and extras) in which each term is active
        "track_lin_vel": (_state(command=rows(0.5, 0, 0), base_lin_vel=rows(0.5, 0, 0)), extra),
        "velocity_progress": (_state(command=rows(0.5, 0, 0), base_lin_vel=rows(0.3, 0, 0)), extra),
        "track_ang_vel": (_state(), extra),
        "track_heading_rate": (_state(), extra),
        "goal_heading": (_state(goal_heading_error=torch.full((n,), 0.3), goal_speed=torch.full((n,), 0.6)), extra),
        "goal_velocity": (_state(goal_velocity=torch.full((n,), 0.3), goal_speed=torch.full((n,), 0.6)), extra),
        "alive": (_state(), extra),
        "termination": (_state(), fell),
        "feet_air_time": (_state(foot_contact=single, foot_mode_time=torch.full((n, 2), 0.3)), extra),
        "feet_clearance": (_state(foot_height=rows(0.09, 0.04)), extra),
        "gait_contact": (_state(foot_contact=single), extra),  # phase 0.3: left in stance, right swinging
        "gait_clearance": (_state(foot_height=rows(0.04, 0.09)), extra),  # the right foot lifted
        "feet_swing_height": (_state(foot_contact=single, foot_height=rows(0.04, 0.2)), extra),
        "feet_slide": (_state(foot_vel_xy=torch.ones(n, 2, 2)), extra),
        "flat_orientation": (_state(projected_gravity=rows(0.3, 0, -0.95)), extra),
        "lin_vel_z": (_state(base_lin_vel=rows(0, 0, 0.5)), extra),
        "ang_vel_xy": (_state(base_ang_vel=rows(0.5, -0.5, 0)), extra),
        "base_height": (_state(base_pos=rows(0, 0, 0.5)), extra),
        "action_rate": (_state(action=torch.ones(n, 29)), extra),
        "joint_limits": (_state(joint_pos=torch.full((n, 29), 1.5)), extra),
        "torques": (_state(torques=torch.full((n, 29), 10.0)), extra),
        "joint_acc": (_state(joint_acc=torch.full((n, 29), 100.0)), extra),
        "undesired_contacts": (_state(contact_force=torch.full((n, 31), 50.0)), extra),
        "stand_still": (_state(joint_pos_rel=torch.full((n, 29), 0.2), moving=torch.zeros(n, dtype=torch.bool)), extra),
        "stand_drift": (_state(base_lin_vel=rows(0.3, 0.4, 0), moving=torch.zeros(n, dtype=torch.bool)), extra),
        "joint_deviation_hip": (_state(joint_pos_rel=dev(HIP_DEVIATION_JOINTS)), extra),
        "joint_deviation_waist": (_state(joint_pos_rel=dev(WAIST_JOINTS)), extra),
        "joint_deviation_arms": (_state(joint_pos_rel=dev(ARM_JOINTS)), extra),
    }
    cfg = RewardConfig(alive=1.0, velocity_progress=1.0, feet_clearance=1.0, gait_contact=1.0, gait_clearance=1.0,
                       feet_swing_height=-1.0, track_heading_rate=1.0, goal_heading=1.0,
                       goal_velocity=1.0, stand_drift=-1.0)  # off by default; signs still tested
    positive = {"track_lin_vel", "velocity_progress", "track_ang_vel", "track_heading_rate", "goal_heading",
                "goal_velocity", "alive", "feet_air_time", "feet_clearance",
                "gait_contact", "gait_clearance"}
    assert set(on) == set(rewards.TERMS) == set(cfg.weights())
    for name, (s, x) in on.items():
        _, parts = rewards.compute(s, cfg, x, 0.02)
        value = parts[name]
        expected = 1.0 if name in positive else -1.0
        assert (torch.sign(value) == expected).all(), f"{name}: {value}"
        if name not in positive:  # and the quiet state gives nothing for penalties
            _, quiet = rewards.compute(_state(), cfg, extra, 0.02)
            assert torch.all(quiet[name] == 0), name
    # stand_drift: the base speed under a stand command only
    walking = _state(base_lin_vel=rows(0.3, 0.4, 0))
    assert torch.allclose(rewards.stand_drift(walking.base_lin_vel[:, :2], ~walking.moving), torch.full((n,), 0.5))
    assert (rewards.stand_drift(walking.base_lin_vel[:, :2], walking.moving) == 0).all()
    # the deviation terms read only their own joints
    hip_only = _state(joint_pos_rel=dev(HIP_DEVIATION_JOINTS))
    _, parts = rewards.compute(hip_only, cfg, extra, 0.02)
    assert (parts["joint_deviation_waist"] == 0).all() and (parts["joint_deviation_arms"] == 0).all()
    # air time: positive only, capped at the threshold, nothing in double stance or when told to stand
    air = lambda t, **k: rewards.compute(_state(foot_contact=single, foot_mode_time=torch.full((n, 2), t), **k),  # noqa: E731
                                         cfg, extra, 0.02)[1]["feet_air_time"]
    assert (air(0.1) > 0).all() and torch.allclose(air(0.9), air(cfg.air_time_threshold))
    assert (air(0.3, moving=torch.zeros(n, dtype=torch.bool)) == 0).all()
    assert (rewards.compute(_state(foot_mode_time=torch.full((n, 2), 0.3)), cfg, extra, 0.02)[1]["feet_air_time"] == 0).all()
    # clearance: the height difference either way, capped, nothing with both feet level or when told to stand
    clear = lambda h, **k: rewards.compute(_state(foot_height=rows(*h), **k), cfg, extra, 0.02)[1]["feet_clearance"]  # noqa: E731
    assert torch.allclose(clear((0.04, 0.09)), clear((0.09, 0.04))) and torch.allclose(clear((0.04, 0.09)), torch.tensor(0.05 * 0.02))
    assert torch.allclose(clear((0.04, 0.5)), clear((0.0, cfg.clearance_cap))) and (clear((0.04, 0.04)) == 0).all()
    assert (clear((0.04, 0.09), moving=torch.zeros(n, dtype=torch.bool)) == 0).all()
    # gait contact: the share of feet following the clock (left stance at phase < 0.55, right half a cycle
    # later), nothing when told to stand
    both, none_ = torch.ones(n, 2, dtype=torch.bool), torch.zeros(n, 2, dtype=torch.bool)
    gait = lambda c, ph, **k: rewards.compute(_state(foot_contact=c, gait_phase=torch.full((n,), ph), **k),  # noqa: E731
                                              cfg, extra, 0.02)[1]["gait_contact"]
    assert torch.allclose(gait(single, 0.3), torch.tensor(0.02)) and torch.allclose(gait(single, 0.8), torch.tensor(0.0))
    assert torch.allclose(gait(~single, 0.8), torch.tensor(0.02)) and torch.allclose(gait(both, 0.3), torch.tensor(0.01))
    assert torch.allclose(gait(both, 0.52), torch.tensor(0.02))  # double support: 0.5-0.55 and 0-0.05
    assert torch.allclose(gait(none_, 0.3), torch.tensor(0.01)) and (gait(single, 0.3, moving=none_[:, 0]) == 0).all()
    # gait clearance: the clock's swing foot above the stance foot, capped; the wrong foot lifted costs;
    # nothing in double support or when told to stand
    gclear = lambda h, ph, **k: rewards.compute(_state(foot_height=rows(*h), gait_phase=torch.full((n,), ph), **k),  # noqa: E731
                                                cfg, extra, 0.02)[1]["gait_clearance"]
    assert torch.allclose(gclear((0.04, 0.09), 0.3), torch.tensor(0.05 * 0.02))  # right swings (its phase 0.8)
    assert torch.allclose(gclear((0.09, 0.04), 0.3), torch.tensor(-0.05 * 0.02))  # the stance foot lifted
    assert torch.allclose(gclear((0.09, 0.04), 0.8), torch.tensor(0.05 * 0.02))  # left swings
    assert torch.allclose(gclear((0.04, 0.5), 0.3), torch.tensor(cfg.clearance_cap * 0.02))
    assert (gclear((0.04, 0.09), 0.52) == 0).all() and (gclear((0.04, 0.09), 0.3, moving=none_[:, 0]) == 0).all()
    # swing height: only feet in the air, zero at the target height
    swing = lambda c, h: rewards.compute(_state(foot_contact=c, foot_height=rows(*h)), cfg, extra, 0.02)[1]["feet_swing_height"]  # noqa: E731
    assert (swing(single, (0.3, cfg.swing_height_target)) == 0).all() and (swing(both, (0.3, 0.3)) == 0).all()
    assert torch.allclose(swing(none_, (0.0, 0.18)), torch.tensor(-(0.08**2 + 0.1**2) * 0.02))
    # progress: linear in the speed along the command up to it, negative against it, 0 for slow commands
    prog = lambda c, v: float(rewards.velocity_progress(torch.tensor([c]), torch.tensor([v]), 0.2))  # noqa: E731
    assert prog([0.5, 0.0], [0.3, 0.0]) == pytest.approx(0.6) and prog([0.5, 0.0], [0.9, 0.0]) == pytest.approx(1.0)
    assert prog([0.0, 0.5], [0.4, 0.25]) == pytest.approx(0.5) and prog([0.5, 0.0], [-0.2, 0.0]) == pytest.approx(-0.4)
    assert prog([0.1, 0.0], [0.1, 0.0]) == 0.0
    # the alive bonus is gone for a dead env; the termination penalty only for it
    assert (rewards.compute(_state(), cfg, fell, 0.02)[1]["alive"] == 0).all()
    assert (rewards.compute(_state(), cfg, extra, 0.02)[1]["termination"] == 0).all()


def test_walking_beats_standing_under_a_move_command() -> None:
    """Per step, tracking a 0.6 m/s command earns clearly more than standing still under it."""
    cfg = RewardConfig()
    n = 1
    extra = {"terminated": torch.zeros(n, dtype=torch.bool), "soft_lower": -torch.ones(29), "soft_upper": torch.ones(29),
             "undesired_bodies": torch.tensor([5]), "contact_threshold": 1.0}
    cmd = torch.tensor([[0.6, 0.0, 0.0]])
    stand, _ = rewards.compute(_state(n, command=cmd), cfg, extra, 0.02)
    walk, _ = rewards.compute(_state(n, command=cmd, base_lin_vel=cmd.clone(), foot_contact=torch.tensor([[True, False]]),
                                     foot_mode_time=torch.full((n, 2), 0.35)), cfg, extra, 0.02)
    assert float(stand) < 0.5 * float(walk), (float(stand), float(walk))


def test_nan_in_one_env_resets_only_that_env(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning log to the working directory
    env = make_env(4)
    for _ in range(3):
        env.step(torch.zeros(4, 29))
    before = env.episode_length_buf.clone()
    env.inject_nan(2)
    obs, rew, dones, extras = env.step(torch.zeros(4, 29))
    assert dones.tolist() == [False, False, True, False]
    assert extras["log"]["/env/unstable_resets"] == 1.0 and env.unstable_total == 1
    assert not extras["time_outs"][2]
    assert env.episode_length_buf[2] == 0 and torch.equal(env.episode_length_buf[[0, 1, 3]], before[[0, 1, 3]] + 1)
    assert torch.isfinite(env.backend.state("qpos")).all() and torch.isfinite(rew).all()
    assert all(torch.isfinite(v).all() for v in obs.values())
    obs, rew, dones, _ = env.step(torch.zeros(4, 29))
    assert not dones.any()


def test_curriculum_promotion_and_demotion() -> None:
    g = torch.Generator().manual_seed(0)
    level = torch.tensor([1, 1, 1, 1, 9, 0])
    walked = torch.tensor([5.0, 0.1, 2.0, 0.2, 6.0, 0.0])
    commanded = torch.tensor([4.0, 4.0, 1.0, 4.0, 4.0, 4.0])
    success = torch.tensor([False, False, False, True, False, False])
    standing = torch.zeros(6, dtype=torch.bool)
    new = curriculum.update_levels(level, walked, commanded, success, standing, 8.0, 0.5, 0.5, 10, g)
    assert new[0] == 2  # walked more than half the tile: promoted
    assert new[1] == 0  # walked less than half the commanded distance: demoted
    assert new[2] == 1  # neither
    assert new[3] == 2  # reached its goal: promoted
    assert 0 <= new[4] < 10  # past the last row: a random row
    assert new[5] == 0  # never below row 0
    still = curriculum.update_levels(level, walked, commanded, success, torch.ones(6, dtype=torch.bool), 8.0, 0.5,
                                     0.5, 10, g)
    assert torch.equal(still, level)


def _step_terrain(tmp_path) -> tuple:
    """A 16 x 16 m field at 5 cm with a 0.2 m step up at x = 1.5 and a gap; one tile table row."""
    res = 0.05
    n = int(16 / res) + 1
    h = np.zeros((n, n), np.float32)
    xs = -8 + np.arange(n) * res
    h[:, xs >= 1.5] = 0.2
    h[:, xs >= 3.0] = 0.4
    h[:, (xs > -3.0) & (xs < -2.5)] = -0.5
    hf = Heightfield(h, res, (-8.0, -8.0))
    hf.save(tmp_path / "heightfield.npz")
    table = pa.table({"row": [0], "col": [0], "type": ["up_stairs"], "difficulty": [0.0], "x_min": [-4.0],
                      "x_max": [4.0], "y_min": [-4.0], "y_max": [4.0], "spawn_x": [0.0], "spawn_y": [0.0],
                      "spawn_z": [0.0], "spawn_yaw": [0.0], "goals": [[{"x": 3.5, "y": 0.0, "z": 0.4}]]})
    pq.write_table(table, tmp_path / "tiles.parquet")
    return tmp_path / "heightfield.npz", tmp_path / "tiles.parquet"


def test_depth_of_known_step_matches_mj_ray(tmp_path) -> None:
    hf_path, tiles_path = _step_terrain(tmp_path)
    env = make_env(3, terrain={"heightfield": str(hf_path), "tiles": str(tiles_path)})
    qpos = env.backend.state("qpos")
    qpos[:, 0] = torch.tensor([0.3, 0.9, -1.8], dtype=qpos.dtype)  # before the step, at it, and before the gap
    qpos[2, 3:7] = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=qpos.dtype)  # env 2 looks back toward the gap
    env.backend.forward(torch.arange(3))
    cam_pos = env.backend.derived("cam_xpos")[:, env.cam_id].float()
    cam_mat = env.backend.derived("cam_xmat")[:, env.cam_id].float()
    depth = env.depth_camera.cast(cam_pos, cam_mat, jitter=False).reshape(3, -1)  # [N, R]
    rot = cam_mat.reshape(3, 3, 3)
    dirs = torch.einsum("nij,rj->nri", rot, env.depth_camera.rays).double()  # [N, R, 3], unit optical axis
    length = dirs.norm(dim=-1)
    group = np.zeros(6, np.uint8)
    group[0] = 1  # the ground
    dist, _ = env.backend.batch.ray(cam_pos.double().numpy()[:, None, :], (dirs / length[..., None]).numpy(),
                                    geomgroup=group)
    ref = torch.from_numpy(dist) / length  # depth along the optical axis
    far = env.cfg.depth.far
    ref = torch.where((torch.from_numpy(dist) < 0) | (ref > far), torch.full_like(ref, far), ref).clamp(min=0.1)
    err = (depth.double() - ref).abs()
    assert (ref < far - 0.05).float().mean() > 0.9  # the scene is mostly within range
    assert float(err.max()) < 0.01, f"max error {float(err.max()):.4f} m"
    # the processed image is the normalised, blurred depth
    img = env.depth_camera.render(cam_pos, cam_mat)
    assert img.shape == (3, 1, 18, 32) and 0 <= float(img.min()) and float(img.max()) <= 1


def _look(yaw: float, pitch: float) -> np.ndarray:
    """[3, 3] camera-to-world rotation of a MuJoCo camera (x right, y up, -z forward) at yaw, pitch down."""
    fwd = np.array([math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch), -math.sin(pitch)])
    left = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    return np.stack([-left, np.cross(fwd, left), -fwd], axis=1)


def test_depth_kernel_matches_mj_ray_on_bumpy_terrain() -> None:
    """Random bumps (no cell planar, so the triangle split matters), a ramp, a pit and the grid's
    edge (no ground beyond it), seen from random camera poses, some looking up or out of the grid."""
    from mujoco.batch import Batch

    from shared.g1 import build_mujoco_model
    from shared.sim.config import DepthConfig
    from shared.sim.depth import camera_rays
    from shared.sim.raycast import cast_depth, terrain_blocks

    rng = np.random.default_rng(3)
    res, n = 0.05, 97
    xs = -2.0 + np.arange(n) * res
    h = rng.uniform(0.0, 0.04, (n, n)).astype(np.float32)  # [y, x]
    h[:, xs > 0.5] += (0.3 * (xs[xs > 0.5] - 0.5)).astype(np.float32)  # ramp
    h[20:40, 10:30] -= 0.6  # pit
    field = Heightfield(h, res, (-2.0, -2.0))
    envs = 24
    xy = rng.uniform(-2.3, 2.3, (envs, 2))  # some cameras outside the grid
    pos = np.concatenate([xy, rng.uniform(0.2, 1.5, (envs, 1)) + 0.3], axis=1)
    rot = np.stack([_look(rng.uniform(-math.pi, math.pi), rng.uniform(-0.3, 1.4)) for _ in range(envs)])
    rays = camera_rays(DepthConfig()).double().numpy()  # [R, 3]
    near, far = 0.1, 2.5
    depth = np.empty((envs, len(rays)), np.float32)
    blocks = terrain_blocks(field.heights)
    cast_depth(*blocks[:3], *blocks.shape, -2.0, -2.0, res, pos, rot, rays, near, far, depth)

    batch = Batch(build_mujoco_model(field), envs)
    batch.forward()
    dirs = np.einsum("nij,rj->nri", rot, rays)  # [N, R, 3], unit optical-axis component
    length = np.linalg.norm(dirs, axis=-1)
    group = np.zeros(6, np.uint8)
    group[0] = 1  # the ground
    dist, _ = batch.ray(pos[:, None, :], dirs / length[..., None], geomgroup=group)
    ref = np.where(dist < 0, far, dist / length)
    ref = np.clip(ref, near, far)
    assert 0.2 < (ref < far).mean() < 0.95  # hits and misses both
    err = np.abs(depth - ref)
    assert err.max() < 1e-3, f"max error {err.max():.5f} m at {np.unravel_index(err.argmax(), err.shape)}"


def test_height_scan_gemm_equals_pointwise_lookup() -> None:
    """HeightMap.scan (one GEMM + one grid_sample) equals height_at on the explicitly rotated and
    translated points, to float rounding, on random bumps, from random poses, some off the grid."""
    from shared.sim.heightmap import HeightMap, scan_pattern

    rng = np.random.default_rng(11)
    field = Heightfield(rng.uniform(-0.3, 0.3, (120, 90)).astype(np.float32), 0.05, (-2.0, -3.0))
    hmap = HeightMap(field)
    n = 64
    xy = torch.as_tensor(rng.uniform(-3.0, 3.0, (n, 2)), dtype=torch.float32)
    yaw = torch.as_tensor(rng.uniform(-math.pi, math.pi, n), dtype=torch.float32)
    pattern = scan_pattern(1.6, 1.0, 0.1)  # [K, 2]
    c, s = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
    px, py = pattern[:, 0], pattern[:, 1]
    points = torch.stack([xy[:, 0:1] + c * px - s * py, xy[:, 1:2] + s * px + c * py], dim=-1)  # [N, K, 2]
    ref = hmap.height_at(points)
    got = hmap.scan(xy, yaw, pattern)
    assert got.shape == (n, len(pattern))
    assert ref.std() > 0.1  # the bumps are seen
    torch.testing.assert_close(got, ref, atol=2e-5, rtol=0)


def test_depth_image_processing() -> None:
    import torch.nn.functional as F

    from shared.sim.depth_image import BLUR_TAPS, process_depth

    rng = np.random.default_rng(0)
    near, far = 0.1, 2.5
    raw = rng.uniform(0.3, 2.0, (3, 18, 32)).astype(np.float32)
    raw[:, :, 16:] = 2.4  # a depth edge down the middle
    none4, none3 = np.zeros((0, 2, 0, 0), np.float32), np.zeros((0, 0, 0), np.float32)

    def run(uniform=none4, normal=none3, edge=0.0, drop=0.0, std=0.0, blur=True, delayed=(False,) * 3,
            previous=None):
        prev = np.full_like(raw, 0.5) if previous is None else previous
        out = np.empty_like(raw)
        process_depth(raw, uniform, normal, edge, 0.1, drop, std, near, far, blur, np.array(delayed), prev, out)
        return out, prev

    # clean: blur (3x3 Gaussian, sigma 1, edges replicated) then normalise, as torch computes it
    taps = torch.tensor(BLUR_TAPS)
    kernel = (taps[:, None] * taps[None, :]).view(1, 1, 3, 3)
    ref = F.conv2d(F.pad(torch.from_numpy(raw)[:, None], (1, 1, 1, 1), mode="replicate"), kernel)[:, 0]
    ref = ((ref - near) / (far - near)).clamp(0, 1).numpy()
    out, prev = run()
    assert abs(float(kernel.sum()) - 1.0) < 1e-6 and np.allclose(out, ref, atol=1e-5)
    assert np.allclose(prev, out)  # the undelayed image becomes the next "previous"
    unblurred, _ = run(blur=False)
    assert np.allclose(unblurred, (raw - near) / (far - near), atol=1e-6)
    # latency: a delayed env sees the previous image, and the new one is kept for the next frame
    old = np.full_like(raw, 0.25)
    out, prev = run(delayed=(False, True, False), previous=old.copy())
    assert np.allclose(out[1], 0.25) and np.allclose(out[[0, 2]], ref[[0, 2]], atol=1e-5)
    assert np.allclose(prev[1], ref[1], atol=1e-5)
    # noise models: holes and edge artifacts read far, where their draw falls below the probability
    u = rng.uniform(0, 1, (3, 2, 18, 32)).astype(np.float32)
    holes, _ = run(uniform=u, drop=0.3, blur=False)
    assert np.array_equal(holes == 1.0, (u[:, 1] < 0.3) | (raw >= far))
    edges, _ = run(uniform=u, edge=1.0, blur=False)
    at_edge = np.zeros(raw.shape, bool)
    at_edge[:, :, 15:17] = True  # both sides of the jump (the random half has jumps of its own)
    assert (edges[at_edge] == 1.0).all() and np.allclose(edges[:, :, 17:], (2.4 - near) / (far - near))
    noisy, _ = run(normal=np.full_like(raw, 1.0), std=0.05, blur=False)
    assert np.allclose(noisy, (np.minimum(raw + 0.05, far) - near) / (far - near), atol=1e-6)


def test_tiles_parquet_errors(tmp_path) -> None:
    pq.write_table(pa.table({"row": [0], "col": [0]}), tmp_path / "bad.parquet")
    with pytest.raises(ValueError, match=r"bad.parquet: missing column\(s\) \['type'"):
        load_tiles(tmp_path / "bad.parquet")


def test_config_errors_name_the_field() -> None:
    with pytest.raises(ConfigError, match="num_envs"):
        build(EnvConfig, {"num_envs": 0})
    with pytest.raises(ConfigError, match="depth.near"):
        build(EnvConfig, {"depth": {"near": 3.0}})
    with pytest.raises(ConfigError, match="actuator_delay_steps"):
        build(EnvConfig, {"randomization": {"actuator_delay_steps": [0, 5]}})
    with pytest.raises(ConfigError, match="terrain.tiles"):
        build(EnvConfig, {"terrain": {"heightfield": "x.npz"}})


def test_randomization_and_delay_run() -> None:
    env = make_env(4, randomization={"friction": True, "base_mass": True, "base_com": True, "pd_gains": True,
                                     "joint_offsets": True, "pushes": True, "actuator_delay": True})
    fr = env.backend.model_field("geom_friction")[:, 0, 0]
    assert ((fr >= 0.3) & (fr <= 1.6)).all() and len(set(fr.tolist())) == 4
    gain = env.backend.model_field("actuator_gainprm")[:, :, 0]
    assert not torch.allclose(gain[0], gain[1])
    assert ((env.delay >= 0) & (env.delay <= 2)).all()
    for _ in range(5):
        obs, rew, dones, _ = env.step(torch.zeros(4, 29))
    assert torch.isfinite(rew).all()


@pytest.mark.parametrize("fast, reference", [({}, {"randomization": {"delay_in_engine": False}}),
                                             ({}, {"persistent_physics": False})], ids=["engine_delay", "persistent"])
def test_physics_speedups_are_bit_identical(fast: dict, reference: dict) -> None:
    """The speed-ups of the CPU step against the plain path: MuJoCo's actuator history (one batch
    call per control step) against ctrl written before each of the 4 physics steps, and one MjData
    per env against a shared one. Same observations, rewards, dones and state, through resets."""
    rand = {k: True for k in ("friction", "base_mass", "base_com", "pd_gains", "joint_offsets", "pushes",
                              "actuator_delay")} | {"actuator_delay_steps": [0, 3]}
    envs = [make_env(6, terminations={"episode_length_s": 0.3}, **(over | {"randomization": rand | over.get(
        "randomization", {})})) for over in (fast, reference)]
    assert envs[0].engine_delay and envs[0].backend.batch.persistent
    assert not (envs[1].engine_delay and envs[1].backend.batch.persistent)
    calls = {"n": 0}
    step = envs[0].backend.batch.step

    def counted(*a, **k):
        calls["n"] += 1
        return step(*a, **k)

    envs[0].backend.batch.step = counted
    g = torch.Generator().manual_seed(0)
    resets, delays = 0, set(envs[0].delay.tolist())
    for _ in range(40):
        act = torch.randn(6, 29, generator=g) * 0.5
        (oa, ra, da, _), (ob, rb, db, _) = (e.step(act) for e in envs)
        for k in oa.keys():
            assert torch.equal(oa[k], ob[k]), k
        assert torch.equal(ra, rb) and torch.equal(da, db)
        resets += int(da.sum())
        delays |= set(envs[0].delay.tolist())
    assert delays == {0, 1, 2, 3}  # every delay was exercised
    assert resets >= 6  # 0.3 s episodes: every env restarted at least once
    assert torch.equal(envs[0].backend.state("qpos"), envs[1].backend.state("qpos"))
    assert calls["n"] == 40  # the fast path: one batch call per control step



def test_mcap_recording_decodes(tmp_path) -> None:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    from shared.sim.recording import EpisodeRecorder

    env = make_env(2)
    env.recorder = EpisodeRecorder(tmp_path / "rec.mcap", [1])
    for _ in range(5):
        env.step(torch.zeros(2, 29))
    env.close()
    counts: dict[str, int] = {}
    with open(tmp_path / "rec.mcap", "rb") as f:
        for _schema, channel, _, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/env1/joint_states":
                assert len(msg.joints) == 29 and msg.joints[0].name == "left_hip_pitch_joint"
            if channel.topic == "/env1/depth":
                assert (msg.width, msg.height, msg.encoding) == (32, 18, "32FC1")
            if channel.topic == "/env1/tile":
                assert msg.entities[0].models[0].data[:4] == b"glTF"
    assert counts == {"/env1/tile": 1, "/env1/joint_states": 5, "/env1/base": 5, "/env1/depth": 5,
                      "/env1/command": 5}


def test_reference_state_init_from_motions(tmp_path) -> None:
    n_frames = 5
    q = np.tile(DEFAULT_JOINT_POS, (n_frames, 1)) + 0.05
    tilt = np.tile([math.cos(0.05), 0.0, math.sin(0.05), 0.0], (n_frames, 1))  # 0.1 rad pitch, no heading
    table = pa.table({"clip_id": ["walk"] * n_frames, "root_pos": np.tile([0.0, 0.0, 0.78], (n_frames, 1)).tolist(),
                      "root_quat_wxyz": tilt.tolist(), "joint_pos": q.tolist(),
                      "joint_vel": np.full((n_frames, 29), 0.3).tolist(),
                      "base_lin_vel": np.tile([0.5, 0.0, 0.0], (n_frames, 1)).tolist(),
                      "base_ang_vel": np.zeros((n_frames, 3)).tolist()})
    pq.write_table(table, tmp_path / "motions.parquet")
    env = make_env(3, reference_init={"motions": str(tmp_path / "motions.parquet"), "probability": 1.0})
    qpos, qvel = env.backend.state("qpos").float(), env.backend.state("qvel").float()
    assert torch.allclose(qpos[:, 7:], torch.as_tensor(q[0], dtype=torch.float32), atol=1e-5)
    assert torch.allclose(qvel[:, 6:], torch.full((3, 29), 0.3), atol=1e-5)
    assert torch.allclose(qpos[:, 2], torch.full((3,), 0.78), atol=1e-4)  # flat ground at z = 0
    assert torch.allclose(qpos[:, 3:7], torch.as_tensor(tilt[0], dtype=torch.float32).expand(3, 4), atol=1e-5)
    assert torch.allclose(qvel[:, 0], torch.full((3,), 0.5 * math.cos(0.1)), atol=1e-4)  # base frame -> world
    pq.write_table(table.drop(["joint_vel"]), tmp_path / "bad.parquet")
    with pytest.raises(ValueError, match="bad.parquet: no column for joint_vel"):
        make_env(1, reference_init={"motions": str(tmp_path / "bad.parquet"), "probability": 1.0})


def test_feet_contact_forces_carry_the_weight() -> None:
    env = make_env(2)
    for _ in range(10):
        env.step(torch.zeros(2, 29))
    s = env._read_state()
    assert s.foot_contact.all()
    weight = float(env.model.body_subtreemass[env.pelvis_id]) * 9.81
    total = s.contact_force[:, env.foot_ids].sum(-1)
    assert ((total > 0.5 * weight) & (total < 2.0 * weight)).all(), total
    assert (s.contact_force[:, env.terminal_ids] == 0).all()


def test_encoder_offsets_shift_what_the_policy_reads_and_what_the_pd_holds() -> None:
    """A calibration offset d: the policy reads q + d, and the PD target (true space) is default - d."""
    env = make_env(4, randomization={"joint_offsets": True, "joint_offset_range": 0.1})
    d = env.joint_offsets.clone()
    assert (d.abs() > 0.01).any() and (d.abs() <= 0.1 + 1e-6).all()
    q = env.backend.state("qpos")[:, 7:].float()
    torch.testing.assert_close(env.backend.state("ctrl").float(), env.default_joint_pos - d)
    frame = env.get_observations()["policy"].view(4, pobs.HISTORY, pobs.OBS_DIM)[:, -1]
    read = frame[:, pobs.SLICES["joint_pos"]] / pobs.SCALES["joint_pos"]
    torch.testing.assert_close(read, q + d - env.default_joint_pos, atol=1e-5, rtol=0)
    # after a step, the PD target is the action's, in the encoders' frame: default + a * scale - d
    a = torch.full((4, 29), 0.1)
    env.step(a)
    torch.testing.assert_close(env.backend.state("ctrl").float(), env.default_joint_pos + a * env.action_scale - d)


LEGS = [".*_hip_.*", ".*_knee_joint", ".*_ankle_.*"]


def test_action_joints_drive_only_the_named_joints_and_hold_the_rest() -> None:
    """env.action_joints = the 12 leg joints: a [N, 12] action moves the legs' PD targets, the other 17
    stay at the default pose, and the observation's last action still has all 29 (the held at 0)."""
    env = make_env(2, action_joints=LEGS)
    assert env.num_actions == 12 and env.driven_ids.tolist() == list(range(12))
    with pytest.raises(ValueError, match=r"expected shape \(2, 12\)"):
        env.step(torch.zeros(2, 29))
    a = torch.linspace(-0.5, 0.5, 12).repeat(2, 1)
    env.step(a)
    ctrl = env.backend.state("ctrl").float()
    torch.testing.assert_close(ctrl[:, :12], env.default_joint_pos[:12] + a * env.action_scale[:12])
    torch.testing.assert_close(ctrl[:, 12:], env.default_joint_pos[12:].expand(2, 17))
    frame = env.get_observations()["policy"].view(2, pobs.HISTORY, pobs.OBS_DIM)[:, -1]
    last = frame[:, pobs.SLICES["last_action"]] / pobs.SCALES["last_action"]
    torch.testing.assert_close(last, torch.cat([a, torch.zeros(2, 17)], dim=-1))
    with pytest.raises(ConfigError, match="action_joints: '.*_elbow' matches no G1 joint"):
        build(EnvConfig, {"action_joints": [".*_elbow"]})  # full match: the joints are '*_elbow_joint'
    with pytest.raises(ConfigError, match="action_joints: lists no joint"):
        build(EnvConfig, {"action_joints": []})


def test_command_curriculum_widens_the_velocity_ranges() -> None:
    from shared.sim.config import CommandConfig

    cc = CommandConfig()
    assert cc.ranges(0.0)["lin_vel_x"] == cc.initial_lin_vel_x and cc.ranges(1.0)["yaw_rate"] == cc.yaw_rate_range
    good, bad = torch.full((8,), 0.9), torch.full((8,), 0.2)
    assert commands.widen(0.0, good, cc) == pytest.approx(cc.curriculum_step)
    assert commands.widen(0.0, bad, cc) == 0.0 and commands.widen(0.95, good, cc) == 1.0
    assert commands.widen(0.3, torch.zeros(0), cc) == 0.3
    g = torch.Generator().manual_seed(0)
    for level in (0.0, 1.0):
        r = cc.ranges(level)
        v = commands.sample_velocity(2000, r, g, "cpu")
        for i, k in enumerate(("lin_vel_x", "lin_vel_y", "yaw_rate")):
            assert r[k][0] <= float(v[:, i].min()) and float(v[:, i].max()) <= r[k][1]
    assert float(commands.sample_velocity(2000, cc.ranges(1.0), g, "cpu")[:, 0].min()) < 0  # backwards too
    # in the env: velocity episodes command inside the current ranges, small commands are zeroed
    env = make_env(16, commands={"velocity_fraction": 1.0, "standing_fraction": 0.0, "curriculum_episodes": 32})
    assert env.velocity_mode.all() and env.command_level == 0.0
    lo, hi = cc.initial_lin_vel_x
    moving = env.command.norm(dim=-1) >= cc.stand_threshold
    assert ((env.command[moving, 0] >= lo - 1e-6) & (env.command[moving, 0] <= hi + 1e-6)).all()
    assert (env.command[~moving] == 0).all()
    # good tracking at the end of velocity episodes raises the level the env samples from
    env.episode_length_buf[:] = 100  # short episodes that tracked well while they lasted: no widening
    env.episode_tracking[:] = 0.9 * 100
    ids = torch.arange(16)
    env._episode_log(ids, torch.ones(16, dtype=torch.bool), torch.zeros(16, dtype=torch.bool))
    assert env.command_level == 0.0
    env.episode_length_buf[:] = env.max_episode_length
    env.episode_tracking[:] = 0.9 * env.max_episode_length
    ids = torch.arange(16)
    # one decision per 32 ending episodes: the 16 short ones above (0.09 each) and 16 good ones average 0.5
    env._episode_log(ids, torch.zeros(16, dtype=torch.bool), torch.ones(16, dtype=torch.bool))
    assert env.command_level == 0.0, "the batch with the short episodes averages below the threshold"
    env._episode_log(ids, torch.zeros(16, dtype=torch.bool), torch.ones(16, dtype=torch.bool))
    assert env.command_level == 0.0, "16 good episodes alone must not decide"
    env._episode_log(ids, torch.zeros(16, dtype=torch.bool), torch.ones(16, dtype=torch.bool))
    assert env.command_level == pytest.approx(cc.curriculum_step)


def test_foot_height_is_measured_above_the_terrain_and_tells_a_lifted_foot() -> None:
    """MdpState.foot_height (feet_clearance reads it): both feet level and low in the stance, and the
    left one higher once its hip and knee flex."""
    env = make_env(2)
    obs = env.get_observations()
    for _ in range(25):
        obs, *_ = env.step(_balance_actions(obs["policy"], env.action_scale))
    h = env.last_state.foot_height
    assert ((h > 0.0) & (h < 0.1)).all(), h
    assert float((h[:, 0] - h[:, 1]).abs().max()) < 0.01, h
    for _ in range(10):
        obs, *_ = env.step(_balance_actions(obs["policy"], env.action_scale) + _lift_left_actions(env.action_scale))
    h = env.last_state.foot_height
    assert (h[:, 0] - h[:, 1] > 0.03).all(), h


def test_gait_clock_appends_the_episode_phase_to_the_observation_and_restarts_at_reset(tmp_path, monkeypatch) -> None:
    """With env.gait.clock, o_t ends in (sin, cos) of 2 pi t / period (t: the episode's time); a reset restarts it."""
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning log to the working directory
    env = make_env(2, depth={"enabled": False}, gait={"clock": True, "period_s": 0.5})
    d = pobs.obs_dim(gait_clock=True)
    phase_slice = pobs.slices(gait_clock=True)["gait_phase"]
    obs = env.get_observations()
    assert d == pobs.OBS_DIM + 2 and obs["policy"].shape == (2, pobs.HISTORY * d) and obs["critic"].shape == (2, d + 3)
    for k in range(1, 8):
        obs, _, dones, _ = env.step(torch.zeros(2, 29))
        assert not dones.any()
        angle = 2 * math.pi * (k * 0.02 / 0.5)
        newest = obs["policy"].reshape(2, pobs.HISTORY, d)[:, -1]
        assert torch.allclose(newest[:, phase_slice], torch.tensor([math.sin(angle), math.cos(angle)]).expand(2, 2),
                              atol=1e-5), k
    # the critic sees the same clean frame (no observation noise here), then the base velocity
    assert torch.equal(newest, obs["critic"][:, :d])
    env.inject_nan(1)
    obs, _, dones, _ = env.step(torch.zeros(2, 29))
    assert dones.tolist() == [False, True]
    hist = obs["policy"].reshape(2, pobs.HISTORY, d)
    assert torch.allclose(hist[1, :, phase_slice], torch.tensor([0.0, 1.0]).expand(pobs.HISTORY, 2))  # phase 0, filled
    angle = 2 * math.pi * (8 * 0.02 / 0.5)
    assert torch.allclose(hist[0, -1, phase_slice], torch.tensor([math.sin(angle), math.cos(angle)]), atol=1e-5)


def test_gait_contact_without_the_clock_is_refused() -> None:
    with pytest.raises(ConfigError, match="rewards.gait_contact.*gait.clock"):
        build(EnvConfig, {"rewards": {"gait_contact": 1.0}})
    with pytest.raises(ConfigError, match="rewards.gait_clearance.*gait.clock"):
        build(EnvConfig, {"rewards": {"gait_clearance": 1.0}})
    assert build(EnvConfig, {"rewards": {"gait_contact": 1.0}, "gait": {"clock": True}}).gait.clock
    with pytest.raises(ConfigError, match="stance_fraction"):
        build(EnvConfig, {"gait": {"stance_fraction": 1.2}})


def _walk_motions(path, period: int = 25, cycles: int = 3, speed: float = 0.5) -> np.ndarray:
    """A motions.parquet with one walk clip of ``cycles`` cycles and a bit: joints swing at the gait period,
    the left foot touches down at frames 5, 5 + period, ...; returns its joint offsets at those frames."""
    import json

    f = np.arange(5 + period * cycles + 10)
    phase = 2 * np.pi * (f - 5) / period
    amp = np.linspace(0.05, 0.4, 29)
    q = DEFAULT_JOINT_POS + amp * np.sin(phase[:, None] + np.linspace(0, 2, 29))
    left = ((f - 5) % period < period // 2) & (f >= 5)
    n = len(f)
    table = pa.table({"clip_index": np.zeros(n, dtype=np.int64), "joint_pos": q.tolist(),
                      "contact_left": left.tolist(), "base_lin_vel": np.tile([speed, 0.0, 0.0], (n, 1)).tolist()})
    meta = {b"clips": json.dumps([{"clip_index": 0, "clip": "walk_test", "kind": "walk"}]).encode()}
    pq.write_table(table.replace_schema_metadata(meta), path)
    return q - DEFAULT_JOINT_POS


def test_reference_cycle_is_the_mean_cycle_from_left_touchdown(tmp_path) -> None:
    from shared.sim import gait

    offsets = _walk_motions(tmp_path / "motions.parquet")
    ref = gait.reference_cycle(tmp_path / "motions.parquet", "walk_test", 50)  # 25 frames -> 50 phase bins
    assert ref.offsets.shape == (50, 29) and ref.cycles == 3 and ref.speed == pytest.approx(0.5)
    np.testing.assert_allclose(ref.offsets[::2], offsets[5:30], atol=1e-5)  # bin 2k = frame 5 + k
    np.testing.assert_allclose(ref.offsets[1], (offsets[5] + offsets[6]) / 2, atol=1e-5)  # interpolated
    with pytest.raises(ValueError, match="motions.parquet: env.gait.reference_clip: no clip 'run'"):
        gait.reference_cycle(tmp_path / "motions.parquet", "run", 50)
    amp = gait.amplitude(torch.tensor([[0.25, 0.0, 0.0], [0.3, 0.4, 0.0], [0.05, 0.0, 0.0], [0.0, 0.0, 0.5]]), 0.5, 0.1)
    assert torch.allclose(amp, torch.tensor([0.5, 1.0, 0.0, 0.0]))


def test_reference_cycle_moves_the_pd_target_by_the_clock(tmp_path) -> None:
    """Zero residual: the PD target is default + amplitude x cycle[next step], amplitude from the command."""
    from shared.sim import gait

    _walk_motions(tmp_path / "motions.parquet")
    cfg = {"clock": True, "period_s": 0.5, "reference_clip": "walk_test", "motions": str(tmp_path / "motions.parquet")}
    env = make_env(2, depth={"enabled": False}, gait=cfg)
    ref = gait.reference_cycle(tmp_path / "motions.parquet", "walk_test", 25)
    for k in range(1, 6):
        amp = gait.amplitude(env.command, ref.speed, 0.1)
        env.step(torch.zeros(2, 29))
        want = env.default_joint_pos + amp[:, None] * torch.as_tensor(ref.offsets[k % 25])
        assert torch.allclose(env.targets, want, atol=1e-5), k
    assert (amp > 0).all()
    # the resolved cycle (as train_cfg.json records it) rebuilds the same env without motions.parquet
    resolved = {"clock": True, "period_s": 0.5, "reference_clip": "walk_test",
                "cycle_offsets": env.gait_cycle.tolist(), "cycle_speed": env.gait_speed}
    again = make_env(2, depth={"enabled": False}, gait=resolved)
    assert torch.equal(again.gait_cycle, env.gait_cycle) and again.gait_speed == env.gait_speed
    with pytest.raises(ConfigError, match="cycle_offsets: expected \\[25, 29\\]"):
        build(EnvConfig, {"gait": resolved | {"cycle_offsets": resolved["cycle_offsets"][:5]}})
    with pytest.raises(ConfigError, match="gait.reference_clip.*gait.clock"):
        build(EnvConfig, {"gait": {"reference_clip": "walk_test"}})
    with pytest.raises(ConfigError, match="period_s.*whole number"):
        build(EnvConfig, {"gait": {"clock": True, "reference_clip": "walk_test", "period_s": 0.81}})
    # stand_amplitude: under a stand command the target steps in place on the cycle at that amplitude
    stand = make_env(2, depth={"enabled": False}, gait=resolved | {"stand_amplitude": 0.3},
                     commands={"standing_fraction": 1.0})
    assert (stand.command == 0).all()
    for k in range(1, 4):
        stand.step(torch.zeros(2, 29))
        want = stand.default_joint_pos + 0.3 * stand.gait_cycle[k % 25]
        assert torch.allclose(stand.targets, want, atol=1e-5), k
    with pytest.raises(ConfigError, match="gait.stand_amplitude: must be in \\[0, 1\\]"):
        build(EnvConfig, {"gait": {"stand_amplitude": -0.1}})


def test_heading_rate_is_the_net_turn_over_the_window_and_restarts_at_reset(tmp_path, monkeypatch) -> None:
    """MdpState.heading_rate = (yaw_t - yaw_{t-W}) / (W dt) over the episode's last W steps (fewer at its start),
    and track_heading_rate reads it, not the instantaneous yaw rate."""
    monkeypatch.chdir(tmp_path)
    env = make_env(3, depth={"enabled": False}, rewards={"heading_window_s": 0.2, "track_heading_rate": 1.0},
                   terminations={"episode_length_s": 0.5})
    w = 10
    gen = torch.Generator().manual_seed(0)
    yaws = [[float(y)] for y in yaw_of(env.backend.state("qpos")[:, 3:7].float())]
    checked = 0
    for _ in range(40):
        _, _, dones, _ = env.step(0.8 * torch.randn(3, 29, generator=gen))
        s = env.last_state
        for i in range(3):
            if dones[i]:  # the state is the next episode's first: its window starts there
                yaws[i] = [float(yaw_of(env.backend.state("qpos")[i:i + 1, 3:7].float()))]
                continue
            yaws[i].append(float(yaw_of(s.base_quat[i:i + 1])))
            unwrapped = torch.tensor(yaws[i]).double()
            steps = torch.remainder(unwrapped.diff() + math.pi, 2 * math.pi) - math.pi
            k = min(w, len(steps))
            want = float(steps[-k:].sum()) / (k * 0.02)
            assert float(s.heading_rate[i]) == pytest.approx(want, abs=1e-4), (i, len(steps))
            checked += 1
    assert checked > 60 and env.last_state.heading_rate.abs().max() > 0.05  # the random actions do turn the base
    s = _state(command=torch.tensor([[0, 0, 0.5]]).repeat(3, 1), base_ang_vel=torch.tensor([[0, 0, -0.7]]).repeat(3, 1),
               heading_rate=torch.full((3,), 0.5))
    extra = {"terminated": torch.zeros(3, dtype=torch.bool), "soft_lower": -torch.ones(29), "soft_upper": torch.ones(29),
             "undesired_bodies": torch.tensor([5, 6]), "contact_threshold": 1.0, "stance_fraction": 0.55}
    _, parts = rewards.compute(s, RewardConfig(track_heading_rate=1.0), extra, 0.02)
    assert torch.allclose(parts["track_heading_rate"], torch.tensor(0.02)) and (parts["track_ang_vel"] < 0.002).all()


def test_goal_terms_read_the_bearing_and_closing_speed_of_the_goal_the_policy_steered_to(tmp_path, monkeypatch) -> None:
    """Goal episodes get the goal's bearing from the base heading and the world-frame speed toward it (from
    qvel, not the base-frame velocity the env rotates); velocity episodes get zeros and no goal reward."""
    monkeypatch.chdir(tmp_path)
    env = make_env(4, depth={"enabled": False}, rewards={"goal_heading": 1.0, "goal_velocity": 1.0},
                   terrain={"spawn_yaw_noise": 0.6})
    env.velocity_mode[:] = torch.tensor([False, False, True, False])
    gen = torch.Generator().manual_seed(3)
    checked = 0
    for _ in range(12):
        goal = env.tiles.goals[env.tile, env.goal_index, :2].clone()
        limit, vel_mode = env.speed_limit.clone(), env.velocity_mode.clone()
        _, _, dones, _ = env.step(0.3 * torch.randn(4, 29, generator=gen))
        s = env.last_state
        qpos, qvel = env.backend.state("qpos").float(), env.backend.state("qvel").float()
        for i in range(4):
            if dones[i]:
                continue
            if vel_mode[i]:
                assert s.goal_speed[i] == 0 and s.goal_heading_error[i] == 0 and s.goal_velocity[i] == 0
                continue
            d = goal[i] - qpos[i, :2]
            bearing = math.remainder(math.atan2(float(d[1]), float(d[0])) - float(yaw_of(qpos[i:i + 1, 3:7])), 2 * math.pi)
            assert float(s.goal_heading_error[i]) == pytest.approx(bearing, abs=1e-4)
            assert float(s.goal_velocity[i]) == pytest.approx(float(qvel[i, :2] @ d / d.norm()), abs=1e-4)
            assert float(s.goal_speed[i]) == pytest.approx(float(limit[i]))
            checked += 1
    assert checked >= 24 and s.goal_heading_error.abs().max() > 0.05  # the spawn yaw noise turns the bases away
    # the terms: exp(-|bearing|) and the capped closing-speed ratio in goal episodes, nothing in velocity ones
    extra = {"terminated": torch.zeros(4, dtype=torch.bool)}
    _, parts = rewards.compute(s, RewardConfig(**{k: 0.0 for k in RewardConfig().weights()} | {
        "goal_heading": 1.0, "goal_velocity": 1.0}), extra, 1.0)
    steer = s.goal_speed > 0
    assert torch.allclose(parts["goal_heading"], torch.exp(-s.goal_heading_error.abs()) * steer)
    ratio = torch.minimum(s.goal_velocity, s.goal_speed) / s.goal_speed.clamp_min(1e-6)
    assert torch.allclose(parts["goal_velocity"], torch.where(steer, ratio, torch.zeros(4)))
    assert parts["goal_heading"][2] == 0 and parts["goal_velocity"][2] == 0


def _turn_motions(path, period: int = 25, rate: float = 0.5) -> np.ndarray:
    """motions.parquet with a walk clip and two turning ones: the left turn is the walk + d(phase), the right
    the walk - d, yawing at +rate / -rate; returns d at the frames after the first left touchdown."""
    import json

    f = np.arange(5 + period * 3 + 10)
    phase = 2 * np.pi * (f - 5) / period
    walk = DEFAULT_JOINT_POS + np.linspace(0.05, 0.4, 29) * np.sin(phase[:, None] + np.linspace(0, 2, 29))
    d = np.zeros((len(f), 29))
    d[:, [2, 8]] = 0.2 * np.cos(phase)[:, None] * np.array([1.0, -1.0])  # the hip yaws, in opposition
    left = (((f - 5) % period < period // 2) & (f >= 5)).tolist()
    n = len(f)
    cols = {"clip_index": [], "joint_pos": [], "contact_left": [], "base_lin_vel": [], "base_ang_vel": []}
    for i, (q, w) in enumerate(((walk, 0.0), (walk + d, rate), (walk - d, -rate))):
        cols["clip_index"] += [i] * n
        cols["joint_pos"] += q.tolist()
        cols["contact_left"] += left
        cols["base_lin_vel"] += [[0.5, 0.0, 0.0]] * n
        cols["base_ang_vel"] += [[0.0, 0.0, w]] * n
    meta = [{"clip_index": i, "clip": c, "kind": "walk"} for i, c in enumerate(("walk_test", "turn_l", "turn_r"))]
    pq.write_table(pa.table(cols).replace_schema_metadata({b"clips": json.dumps(meta).encode()}), path)
    return d[5:]


def test_turn_cycle_is_half_the_turning_clips_difference_and_steers_the_pd_target(tmp_path) -> None:
    """turn cycle = (left clip's cycle - right's) / 2 at the clips' yaw rate; the PD target adds it x the yaw
    command / that rate (clipped), and a turn in place steps the walking cycle too."""
    from shared.sim import gait

    path = tmp_path / "motions.parquet"
    d = _turn_motions(path)
    turn = gait.turn_cycle(path, "turn_l", "turn_r", 25)
    assert turn.rate == pytest.approx(0.5) and turn.offsets.shape == (25, 29)
    np.testing.assert_allclose(turn.offsets, d[:25], atol=1e-5)
    with pytest.raises(ValueError, match="turn_clips: 'turn_r' turns at -0.500 rad/s.*the first must turn left"):
        gait.turn_cycle(path, "turn_r", "turn_l", 25)
    with pytest.raises(ValueError, match="env.gait.turn_clips: no clip 'spin'"):
        gait.turn_cycle(path, "spin", "turn_r", 25)
    cmd = torch.tensor([[0.0, 0.0, 1.0], [0.5, 0.0, -0.25], [0.25, 0.0, 0.0], [0.0, 0.0, 0.05]])
    assert torch.allclose(gait.turn_amplitude(cmd, 0.5, 0.1), torch.tensor([1.0, -0.5, 0.0, 0.0]))
    # a turn in place steps at its turn amplitude; without a turn cycle it does not step at all
    assert torch.allclose(gait.amplitude(cmd, 0.5, 0.1, 0.5), torch.tensor([1.0, 1.0, 0.5, 0.0]))
    assert torch.allclose(gait.amplitude(cmd, 0.5, 0.1), torch.tensor([0.0, 1.0, 0.5, 0.0]))

    cfg = {"clock": True, "period_s": 0.5, "reference_clip": "walk_test", "motions": str(path),
           "turn_clips": ["turn_l", "turn_r"]}
    env = make_env(2, depth={"enabled": False}, gait=cfg, commands={"velocity_fraction": 1.0})
    walk = gait.reference_cycle(path, "walk_test", 25)
    env.velocity_command[:] = torch.tensor([[0.0, 0.0, 0.4], [0.3, 0.0, -1.0]])
    env.command[:] = env.velocity_command
    for k in range(1, 6):
        c = env.command.clone()
        env.step(torch.zeros(2, 29))
        want = (env.default_joint_pos + gait.amplitude(c, walk.speed, 0.1, 0.5)[:, None] * torch.as_tensor(walk.offsets[k])
                + gait.turn_amplitude(c, 0.5, 0.1)[:, None] * torch.as_tensor(turn.offsets[k]))
        assert torch.allclose(env.targets, want, atol=1e-5), k
    assert torch.allclose(gait.turn_amplitude(c, 0.5, 0.1), torch.tensor([0.8, -1.0]))
    # the resolved turn cycle (train_cfg.json) rebuilds the same env without motions.parquet
    resolved = {"clock": True, "period_s": 0.5, "reference_clip": "walk_test", "turn_clips": ["turn_l", "turn_r"],
                "cycle_offsets": env.gait_cycle.tolist(), "cycle_speed": env.gait_speed,
                "turn_offsets": env.turn_cycle.tolist(), "turn_rate": env.turn_rate}
    again = make_env(2, depth={"enabled": False}, gait=resolved)
    assert torch.equal(again.turn_cycle, env.turn_cycle) and again.turn_rate == env.turn_rate
    with pytest.raises(ConfigError, match="turn_offsets: expected \\[25, 29\\]"):
        build(EnvConfig, {"gait": resolved | {"turn_offsets": resolved["turn_offsets"][:3]}})
    with pytest.raises(ConfigError, match="turn_clips: expected \\[left clip, right clip\\]"):
        build(EnvConfig, {"gait": {"turn_clips": ["turn_l"]}})
    with pytest.raises(ValueError, match="env.gait.turn_clips.*set env.gait.reference_clip"):
        make_env(2, depth={"enabled": False}, gait={"clock": True, "turn_clips": ["turn_l", "turn_r"]})


def test_first_goal_fraction_ends_goal_episodes_at_the_first_goal() -> None:
    """first_goal_fraction: a goal episode drawn for it ends at the tile's first goal and stands (a zero
    command, success on the timeout); the others go on to the tile's second goal."""
    over = {"velocity_fraction": 0.0, "standing_fraction": 0.0}
    runs = {}
    for frac in (0.0, 1.0):
        env = make_env(2, commands=over | {"first_goal_fraction": frac}, depth={"enabled": False})
        t = env.tiles  # the flat grid has one goal per tile: add a second 2 m east of the first
        second = t.goals + torch.tensor([2.0, 0.0, 0.0])
        env.tiles = TileTable(**{**vars(t), "goals": torch.cat([t.goals, second], dim=1),
                                 "num_goals": torch.full_like(t.num_goals, 2)})
        env.reset()
        assert env.first_goal_only.tolist() == [frac == 1.0] * 2
        qpos = env.backend.state("qpos")
        qpos[:, :2] = env.tiles.goals[env.tile, 0, :2].to(qpos.dtype)  # the base on the first goal
        env.backend.forward(torch.arange(2))
        env.step(torch.zeros(2, 29))
        runs[frac] = env
    on, off = runs[1.0], runs[0.0]
    assert on.goal_reached.all() and (on.command == 0).all()
    assert not off.goal_reached.any() and (off.goal_index == 1).all() and (off.command[:, 0] > 0.3).all()
    half = make_env(256, commands=over | {"first_goal_fraction": 0.5}, depth={"enabled": False})
    assert 0.35 < float(half.first_goal_only.float().mean()) < 0.65
    assert not make_env(8, commands=over).first_goal_only.any()
    with pytest.raises(ConfigError, match="first_goal_fraction"):
        build(EnvConfig, {"commands": {"first_goal_fraction": -0.1}})


def test_stop_fraction_zeroes_velocity_resamples() -> None:
    """stop_fraction: the share of velocity-mode resamples that command a stop mid-episode."""
    over = {"velocity_fraction": 1.0, "standing_fraction": 0.0, "resample_s": [0.02, 0.02]}  # level 0 ranges
    walk = make_env(8, commands=over)
    stop = make_env(8, commands=over | {"stop_fraction": 1.0})
    for env in (walk, stop):
        assert (env.command[:, 0] > 0).all(), "the reset samples a walking command (the range starts at 0.3 m/s)"
        env.step(torch.zeros(8, 29))
    assert (walk.command[:, 0] >= 0.3 - 1e-6).all()
    assert (stop.command == 0).all() and (stop.velocity_command == 0).all() and not stop.standing.any()
    half = make_env(256, commands=over | {"stop_fraction": 0.5}, depth={"enabled": False})
    half.step(torch.zeros(256, 29))
    share = float((half.command.norm(dim=-1) == 0).float().mean())
    assert 0.35 < share < 0.65, share
    with pytest.raises(ConfigError, match="stop_fraction"):
        build(EnvConfig, {"commands": {"stop_fraction": 1.5}})
