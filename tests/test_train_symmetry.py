"""The left-right mirror of observations and actions (stages/train/symmetry.py), checked against MuJoCo."""

from __future__ import annotations

import math

import click
import pytest
import torch
from tensordict import TensorDict

from shared import amp_state
from shared import policy_obs as pobs
from shared.config import build
from shared.g1 import JOINT_NAMES
from shared.sim import EnvConfig, ParkourEnv
from stages.train.symmetry import Mirror, augment, joint_mirror, mirror_for_env

torch.set_num_threads(1)
J = list(JOINT_NAMES)


def _random_obs(b: int, gait_clock: bool) -> TensorDict:
    d = pobs.obs_dim(gait_clock)
    g = torch.Generator().manual_seed(3)
    return TensorDict({"policy": torch.randn(b, 8 * d, generator=g), "critic": torch.randn(b, d + 3, generator=g),
                       "amp": torch.randn(b, 8 * amp_state.AMP_DIM, generator=g),
                       "height_scan": torch.randn(b, 17 * 11, generator=g),
                       "depth": torch.rand(b, 1, 18, 32, generator=g)}, batch_size=[b])


def test_joint_mirror_swaps_sides_and_negates_roll_and_yaw() -> None:
    src, sign = joint_mirror()
    assert sorted(src) == list(range(29))
    assert src[J.index("left_hip_roll_joint")] == J.index("right_hip_roll_joint")
    assert sign[J.index("left_hip_roll_joint")] == -1.0 and sign[J.index("right_shoulder_yaw_joint")] == -1.0
    assert src[J.index("right_knee_joint")] == J.index("left_knee_joint") and sign[J.index("right_knee_joint")] == 1.0
    w = J.index("waist_yaw_joint")
    assert src[w] == w and sign[w] == -1.0
    assert sign[J.index("waist_pitch_joint")] == 1.0 and sign[J.index("left_ankle_pitch_joint")] == 1.0


def test_a_leg_only_action_mirrors_within_the_legs_and_an_unpaired_set_is_refused() -> None:
    """env.action_joints = the 12 legs: the action mirror is the 29-joint mirror restricted to them."""
    from shared.config import ConfigError
    from stages.train.config import TrainConfig
    from stages.train.symmetry import action_mirror

    legs = tuple(range(12))
    m, full = Mirror(False, (17, 11), driven=legs), Mirror(False, (17, 11))
    a = torch.randn(6, 12, generator=torch.Generator().manual_seed(0))
    padded = torch.cat([a, torch.zeros(6, 17)], dim=-1)
    torch.testing.assert_close(m.actions(a), full.actions(padded)[:, :12])
    torch.testing.assert_close(m.actions(m.actions(a)), a)
    assert action_mirror(legs)[0][J.index("left_knee_joint")] == J.index("right_knee_joint")
    with pytest.raises(ValueError, match="drives \\['left_knee_joint'\\] without their mirrored joints"):
        action_mirror((J.index("left_knee_joint"),))
    env = {"action_joints": [".*_hip_.*", ".*_knee_joint", ".*_ankle_.*"]}
    assert build(TrainConfig, {"symmetry": {"augmentation": True}, "env": env}, "train").symmetry.enabled
    with pytest.raises(ConfigError, match="train.symmetry: env.action_joints drives \\['left_knee_joint'\\]"):
        build(TrainConfig, {"symmetry": {"augmentation": True}, "env": {"action_joints": ["left_knee_joint"]}},
              "train")


@pytest.mark.parametrize("gait_clock", [False, True])
def test_mirror_is_an_involution_on_every_group(gait_clock: bool) -> None:
    m = Mirror(gait_clock, (17, 11))
    obs = _random_obs(5, gait_clock)
    once = m.observations(obs)
    for k in obs.keys():
        assert once[k].shape == obs[k].shape
        assert not torch.allclose(once[k], obs[k]), k
        assert torch.equal(m.group(k, once[k]), obs[k]), k
    a = torch.randn(5, 29)
    assert torch.equal(m.actions(m.actions(a)), a)


def test_mirror_of_named_terms() -> None:
    m = Mirror(True, (17, 11))
    frame = torch.zeros(1, pobs.obs_dim(True))
    sl = pobs.slices(True)
    frame[0, sl["base_ang_vel"]] = torch.tensor([0.1, 0.2, 0.3])
    frame[0, sl["velocity_command"]] = torch.tensor([0.5, 0.2, -0.4])
    frame[0, sl["gait_phase"]] = torch.tensor([math.sin(0.6), math.cos(0.6)])
    frame[0, sl["joint_pos"].start + J.index("left_hip_roll_joint")] = 0.25
    out = m.group("policy", frame.repeat(1, 8))[0, -frame.shape[1]:]
    assert torch.allclose(out[sl["base_ang_vel"]], torch.tensor([-0.1, 0.2, -0.3]))
    assert torch.allclose(out[sl["velocity_command"]], torch.tensor([0.5, -0.2, 0.4]))
    # phi + 1/2: the right foot's clock is the left's half a cycle later
    assert torch.allclose(out[sl["gait_phase"]], torch.tensor([math.sin(0.6 + math.pi), math.cos(0.6 + math.pi)]),
                          atol=1e-6)
    assert out[sl["joint_pos"].start + J.index("right_hip_roll_joint")] == -0.25
    scan = torch.arange(17 * 11, dtype=torch.float32)[None]
    mirrored = m.group("height_scan", scan).view(17, 11)
    assert torch.equal(mirrored[:, 0], scan.view(17, 11)[:, -1])


def test_mirror_refuses_unknown_groups_and_widths() -> None:
    m = Mirror(False, (17, 11))
    with pytest.raises(ValueError, match="'privileged'"):
        m.group("privileged", torch.zeros(2, 4))
    with pytest.raises(ValueError, match="'policy' is 97 wide"):
        m.group("policy", torch.zeros(2, 97))
    with pytest.raises(ValueError, match="height_scan"):
        m.group("height_scan", torch.zeros(2, 10))


QUIET = {"randomization": {k: False for k in ("friction", "base_mass", "base_com", "pd_gains", "joint_offsets",
                                              "pushes", "actuator_delay")} | {"reset_joint_pos": 0.0,
                                                                              "reset_base_vel": 0.0},
         "observations": {"noise": False}, "depth": {"enabled": False},
         "terrain": {"spawn_xy_noise": 0.0, "spawn_yaw_noise": 0.3},
         "commands": {"standing_fraction": 0.0, "velocity_fraction": 1.0, "resample_s": [1e6, 1e6]},
         "reference_init": {"probability": 0.0}}


def test_mirrored_robot_sees_mirrored_observations() -> None:
    """Env 1 starts as env 0's mirror image and takes the mirrored actions: MuJoCo must give it M(obs)."""
    env = ParkourEnv(build(EnvConfig, dict(QUIET, num_envs=2, nthread=1)))
    m = mirror_for_env(env)
    src, sign = (torch.tensor(v) for v in joint_mirror())
    g = torch.Generator().manual_seed(0)
    b = env.backend
    qpos, qvel = b.state("qpos"), b.state("qvel")
    q0 = qpos[0].clone()
    q0[7:] += 0.15 * torch.randn(29, generator=g).to(q0.dtype)  # an asymmetric pose and motion
    v0 = (0.3 * torch.randn(qvel.shape[1], generator=g)).to(qvel.dtype)
    q0[2] += 0.3  # airborne for the first ~12 steps
    q1, v1 = q0.clone(), v0.clone()  # the same point, reflected about the world x-z plane through it
    q1[3:7] = q0[3:7] * torch.tensor([1.0, -1.0, 1.0, -1.0], dtype=q0.dtype)  # S R S
    q1[7:] = q0[7:][src] * sign.to(q0.dtype)
    v1[:3] = v0[:3] * torch.tensor([1.0, -1.0, 1.0], dtype=v0.dtype)  # world linear velocity: a vector
    v1[3:6] = v0[3:6] * torch.tensor([-1.0, 1.0, -1.0], dtype=v0.dtype)  # body angular velocity: a pseudo-vector
    v1[6:] = v0[6:][src] * sign.to(v0.dtype)
    qpos[0], qpos[1], qvel[0], qvel[1] = q0, q1, v0, v1
    b.forward(torch.tensor([0, 1]))
    env.velocity_mode[:] = True
    env.velocity_command[:] = torch.tensor([[0.4, 0.1, 0.3], [0.4, -0.1, -0.3]])
    for _ in range(8):
        a0 = 0.5 * torch.randn(1, 29, generator=g)
        obs, _, dones, _ = env.step(torch.cat([a0, m.actions(a0)]))
        assert not dones.any()
    assert not env.last_state.foot_contact.any()  # still in the air (contacts amplify any difference chaotically)
    worst = {k: float((m.group(k, obs[k][:1]) - obs[k][1:]).abs().max()) for k in ("policy", "critic", "amp",
                                                                                 "height_scan")}
    # every history frame is new: a mirror image up to the URDF's own asymmetry (the torso's centre of mass
    # sits 0.34 mm left, inertia frames are tilted: ~1e-3 after 8 steps); one wrong sign is off by 0.1-1
    assert max(worst.values()) < 1e-2, worst
    # and the test can fail: the unmirrored observation differs by far more
    assert float((obs["policy"][:1] - obs["policy"][1:]).abs().max()) > 0.1


def test_augment_stacks_originals_then_mirrors() -> None:
    env = ParkourEnv(build(EnvConfig, dict(QUIET, num_envs=2, nthread=1)))
    obs = env.get_observations()
    a = torch.randn(2, 29)
    obs2, a2 = augment(env, obs, a)
    assert obs2.batch_size[0] == 4 and a2.shape == (4, 29)
    assert torch.equal(obs2["policy"][:2], obs["policy"]) and torch.equal(a2[:2], a)
    assert torch.equal(a2[2:], mirror_for_env(env).actions(a))
    assert augment(env, None, a)[0] is None and augment(env, obs, None)[1] is None


# ------------------------------------------------------------------ the turn probe (stages/train/turn_probe.py)
def test_turn_probe_holds_each_command_and_measures_heading() -> None:
    from stages.train.evaluate import yaw_following
    from stages.train.turn_probe import probe, with_command

    class Hold(torch.nn.Module):
        """Zero residual actions (the default pose under PD) that also record the commands they see."""

        def __init__(self) -> None:
            super().__init__()
            self.seen: list[torch.Tensor] = []
            self.sampled: list[bool] = []

        def forward(self, obs, stochastic_output: bool = False) -> torch.Tensor:
            frames = obs["policy"].reshape(len(obs["policy"]), pobs.HISTORY, -1)
            self.seen.append(frames[:, :, pobs.SLICES["velocity_command"]].clone())
            self.sampled.append(stochastic_output)
            return torch.zeros(len(frames), 29)

    cmds = ((0.5, 0.0, 0.0), (0.0, 0.0, 1.0))
    actor = Hold()
    recs = probe(actor, {k: v for k, v in QUIET.items() if k != "terrain"}, cmds, envs_per_command=2, seconds=0.4)
    assert [r["command"] for r in recs] == [list(c) for c in cmds] and all(r["envs"] == 2 for r in recs)
    # every frame of every step, the reset frame included, carries the held command
    want = torch.tensor([c for c in cmds for _ in range(2)])[:, None].expand(4, pobs.HISTORY, 3)
    assert len(actor.seen) == 20 and all(torch.allclose(s, want) for s in actor.seen)
    # a robot held in its default pose stands for 0.4 s and does not turn; its base sways ~4 cm as it
    # starts to topple (under PD alone it falls in ~1.3 s), far below a walk's 0.4+ m/s
    assert all(r["alive"] == 2 and abs(r["heading_rate"]) < 0.05 and 0 < r["speed"] < 0.2 for r in recs), recs
    assert actor.sampled == [False] * 20
    probe(actor, {k: v for k, v in QUIET.items() if k != "terrain"}, cmds[:1], envs_per_command=1, seconds=0.1,
          stochastic=True)
    assert actor.sampled[20:] == [True] * 5
    # yaw_following: heading rate / commanded rate over the yaw commands with a survivor
    recs = [{"command": [0.5, 0.0, 0.0], "heading_rate": 0.3}, {"command": [0.5, 0.0, 0.5], "heading_rate": 0.25},
            {"command": [0.0, 0.0, -1.0], "heading_rate": 0.5}, {"command": [0.0, 0.0, 1.0], "heading_rate": math.nan}]
    assert yaw_following(recs) == pytest.approx((0.5 - 0.5) / 2)
    assert yaw_following(recs[1:2]) == pytest.approx(0.5) and math.isnan(yaw_following(recs[:1]))
    # the CLI's --command parses three numbers and names the option when it cannot
    from stages.train.turn_probe import parse_command
    assert parse_command("0.4,0,-0.5") == (0.4, 0.0, -0.5)
    with pytest.raises(click.BadParameter, match="'0.4,0' is not three comma-separated numbers"):
        parse_command("0.4,0")
    flat = torch.zeros(1, 8 * 96)
    patched = with_command(flat, torch.tensor([[0.1, 0.2, 0.3]])).view(8, 96)
    assert torch.equal(patched[:, pobs.SLICES["velocity_command"]], torch.tensor([0.1, 0.2, 0.3]).expand(8, 3))
    assert torch.isclose(patched.abs().sum(), torch.tensor(8 * 0.6))


# ------------------------------------------------------------------ the stop probe (stages/train/stop_probe.py)
def test_stop_probe_walks_then_stops_by_each_schedule() -> None:
    from stages.train.stop_probe import SCHEDULES, forward_command, probe

    assert [forward_command(s, 0.5, 0.6, 1.0, 1.0) for s in SCHEDULES] == [0.6, 0.6, 0.6]
    assert [forward_command(s, 1.5, 0.6, 1.0, 1.0) for s in SCHEDULES] == [0.6, 0.0, pytest.approx(0.3)]
    assert [forward_command(s, 2.5, 0.6, 1.0, 1.0) for s in SCHEDULES] == [0.6, 0.0, 0.0]
    with pytest.raises(ValueError, match="'glide'"):
        forward_command("glide", 0.0, 0.6, 1.0, 1.0)

    class Hold(torch.nn.Module):
        """Zero residual actions that record the newest frame's command."""

        def __init__(self) -> None:
            super().__init__()
            self.seen: list[torch.Tensor] = []

        def forward(self, obs, stochastic_output: bool = False) -> torch.Tensor:
            frames = obs["policy"].reshape(len(obs["policy"]), pobs.HISTORY, -1)
            self.seen.append(frames[:, -1, pobs.SLICES["velocity_command"]].clone() / pobs.SCALES["velocity_command"])
            return torch.zeros(len(frames), 29)

    actor = Hold()
    cfg = {k: v for k, v in QUIET.items() if k != "terrain"}
    recs = probe(actor, cfg, envs_per_schedule=1, speed=0.6, walk_s=0.2, stand_s=0.4, ramp_s=0.2)
    assert [r["schedule"] for r in recs] == list(SCHEDULES) and len(actor.seen) == 30
    vx = torch.stack([s[:, 0] for s in actor.seen])  # [steps, schedules] forward command the policy saw
    assert torch.allclose(vx[:10], torch.full((10, 3), 0.6), atol=1e-5)  # walking before the stop
    assert torch.allclose(vx[10:, 0], torch.full((20,), 0.6), atol=1e-5)  # walk holds its command
    assert (vx[10:, 1] == 0).all()  # abrupt: zero from the stop on
    ramp = vx[10:, 2]
    # ramp: down 0.06 m/s a step from the stop; 0.06 is below the stand threshold (0.1) and zeroed
    want = torch.tensor([0.6 - 0.06 * k for k in range(9)] + [0.0] * 11)
    assert torch.allclose(ramp, want, atol=1e-5), ramp
    # the default pose under PD stands the 0.6 s: every env alive, no fall to time
    assert all(r["alive_at_stop"] == 1 and r["alive_at_end"] == 1 and r["median_fall_after_stop_s"] is None
               for r in recs), recs
    # drift: without a reference cycle the command moves nothing, so the three sway alike (the default pose
    # rocks a few cm under PD) and none walks off
    drift = [r["drift_m"] for r in recs]
    assert 0 < drift[0] < 0.15 and max(drift) - min(drift) < 1e-3, drift
