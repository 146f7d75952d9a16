"""The assistive support of the train stage (stages/train/assist.py): its schedule, its wrench, and the env hook."""

from __future__ import annotations

import math

import pytest
import torch

from shared.config import ConfigError, build
from shared.sim import ParkourEnv
from shared.sim.config import EnvConfig
from stages.train.assist import Support, anneal, lift_force, upright_torque
from stages.train.config import AssistConfig, TrainConfig


def _env(n: int = 16) -> ParkourEnv:
    return ParkourEnv(build(EnvConfig, {"num_envs": n, "seed": 3, "randomization": {"pushes": False}}, "env"))


def test_anneal_holds_then_falls_linearly_to_zero() -> None:
    assert [anneal(i, 10, 30) for i in (0, 10, 15, 20, 30, 99)] == [1.0, 1.0, 0.75, 0.5, 0.0, 0.0]
    assert anneal(5, 5, 5) == 1.0 and anneal(6, 5, 5) == 0.0


def test_lift_is_one_sided_and_capped() -> None:
    cfg = AssistConfig(height=0.7, height_kp=1000.0, height_kd=100.0, max_lift=0.5)
    f = lift_force(torch.tensor([0.8, 0.6, 0.6, 0.2]), torch.tensor([0.0, 0.0, -0.5, 0.0]), cfg, weight=300.0)
    # above the height: nothing; 0.1 m below: 100 N; falling at 0.5 m/s adds 50 N; far below: the cap
    assert f.tolist() == pytest.approx([0.0, 100.0, 150.0, 150.0])


def test_upright_torque_turns_a_tilted_body_back_and_leaves_yaw_alone() -> None:
    cfg = AssistConfig(tilt_kp=200.0, tilt_kd=3.0)
    t = 0.3
    up = torch.tensor([[math.sin(t), 0.0, math.cos(t)]])  # tilted toward +x: a rotation about +y
    tau = upright_torque(up, torch.zeros(1, 3), cfg)[0]
    assert tau.tolist() == pytest.approx([0.0, -200.0 * math.sin(t), 0.0], abs=1e-4)  # back about -y
    tau = upright_torque(torch.tensor([[0.0, 0.0, 1.0]]), torch.tensor([[1.0, -2.0, 5.0]]), cfg)[0]
    assert tau.tolist() == pytest.approx([-3.0, 6.0, 0.0])  # roll and pitch rates damped, yaw rate free


def test_support_holds_up_a_robot_that_falls_without_it_and_is_not_read_as_contact() -> None:
    free, held = _env(), _env()
    held.support = Support(held, AssistConfig(enabled=True, anneal_iterations=(1000, 1000)), steps_per_iteration=24)
    fell = {id(free): torch.zeros(16, dtype=torch.bool), id(held): torch.zeros(16, dtype=torch.bool)}
    g = torch.Generator().manual_seed(0)
    pelvis_force = 0.0
    for _ in range(150):  # 3 s of random actions (the zero action alone falls in ~1.1 s)
        a = 0.5 * torch.randn(16, 29, generator=g)
        for env in (free, held):
            _, _, done, extras = env.step(a)
            fell[id(env)] |= done & ~extras["time_outs"]
        pelvis_force = max(pelvis_force, float(held.last_state.contact_force[:, held.pelvis_id].max()))
    assert fell[id(free)].all()
    assert not fell[id(held)].any()
    applied = held.backend.state("xfrc_applied")[:, held.pelvis_id].abs().sum(-1)
    assert (applied > 0).all()  # the wrench acts ...
    assert pelvis_force == 0.0  # ... and is not read as pelvis contact (which would end the episode)


def test_support_level_follows_the_iteration_and_resumes_mid_schedule() -> None:
    env = _env(4)
    cfg = AssistConfig(enabled=True, anneal_iterations=(1, 3))
    s = Support(env, cfg, steps_per_iteration=2)
    levels = []
    for _ in range(8):
        _, wrench = s(env)
        levels.append(s.level)
    assert levels == [1.0, 1.0, 1.0, 0.75, 0.5, 0.25, 0.0, 0.0]
    assert (wrench == 0).all()  # at level 0 no wrench at all
    resumed = Support(env, cfg, steps_per_iteration=2, first_iteration=2)
    resumed(env)
    assert resumed.level == 0.5


def test_env_logs_the_support_level() -> None:
    env = _env(4)
    env.support = Support(env, AssistConfig(enabled=True, anneal_iterations=(0, 2)), steps_per_iteration=2)
    env.step(torch.zeros(4, 29))
    _, _, _, extras = env.step(torch.zeros(4, 29))
    assert float(extras["log"]["/curriculum/support_level"]) == 0.75
    assert "/curriculum/support_level" not in _env(4).step(torch.zeros(4, 29))[3]["log"]


def test_bad_assist_config_names_the_field() -> None:
    with pytest.raises(ConfigError, match="assist.anneal_iterations"):
        build(TrainConfig, {"assist": {"anneal_iterations": [5, 2]}}, "train")


class _Charge:
    """A support that applies nothing and charges a fixed cost per second."""

    level = 1.0

    def __init__(self, env: ParkourEnv, cost: float):
        self.body, self.cost = env.pelvis_id, torch.full((env.num_envs,), cost)

    def __call__(self, env: ParkourEnv) -> tuple[int, torch.Tensor]:
        return self.body, torch.zeros(env.num_envs, 6)


def test_env_takes_the_support_cost_off_the_reward() -> None:
    plain, charged = _env(4), _env(4)
    charged.support = _Charge(charged, cost=2.5)
    a = torch.zeros(4, 29)
    for _ in range(3):
        _, r_plain, _, _ = plain.step(a)
        _, r_charged, _, extras = charged.step(a)
        assert (r_plain - r_charged).tolist() == pytest.approx([2.5 * charged.dt] * 4)
    assert float(extras["log"]["/reward/support_cost"]) == pytest.approx(2.5 * charged.dt)


def test_support_cost_charges_the_help_in_radians_and_body_weights() -> None:
    env = _env(4)
    cfg = AssistConfig(enabled=True, anneal_iterations=(10, 10), cost=3.0, tilt_kd=0.0)
    s = Support(env, cfg, steps_per_iteration=24)
    qpos = env.backend.state("qpos")
    qpos[:, 3:7] = torch.tensor([math.cos(0.1), 0.0, math.sin(0.1), 0.0], dtype=qpos.dtype)  # 0.2 rad pitch
    qpos[:, 2] += 1.0  # above the lift's height: no lift
    _, wrench = s(env)
    assert wrench[:, 2].abs().max() == 0.0
    assert s.cost.tolist() == pytest.approx([3.0 * math.sin(0.2)] * 4, rel=1e-4)
    free = Support(env, AssistConfig(enabled=True), 24)
    free(env)
    assert free.cost is None  # cost 0: nothing charged


def test_paced_support_drops_only_after_iterations_of_long_episodes() -> None:
    env = _env(4)
    cfg = AssistConfig(enabled=True, anneal_iterations=(100, 100), advance_episode_s=1.0, level_step=0.25)
    s = Support(env, cfg, steps_per_iteration=2)
    paces = []
    # each call counts the envs the previous step reset (episode_length_buf 0): 7 = none, 0 = all four;
    # an iteration (2 steps) with any reset here averages <= 0.16 s episodes, one without is long
    for buf in (7, 7, 7, 7, 0, 7, 7, 7, 7):
        env.episode_length_buf[:] = buf
        s(env)
        paces.append(s.pace)
    assert paces == [1.0, 1.0, 0.75, 0.75, 0.75, 0.75, 0.5, 0.5, 0.25]
    assert s.level == 0.25
    resumed = Support(env, cfg, steps_per_iteration=2, first_iteration=3, pace=0.25)
    assert resumed.level == 0.25
