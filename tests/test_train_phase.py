"""The train stage's later phase (stages/train/phase.py): new reward weights from an iteration on."""

from __future__ import annotations

import re

import pytest
import torch

from shared.config import ConfigError, build
from shared.sim import ParkourEnv
from shared.sim.config import EnvConfig
from stages.train.config import PhaseConfig, TrainConfig
from stages.train.phase import Phase


def _env(n: int = 4) -> ParkourEnv:
    return ParkourEnv(build(EnvConfig, {"num_envs": n, "seed": 3, "randomization": {"pushes": False}}, "env"))


def test_new_reward_weights_change_the_reward_from_the_next_step_and_leave_the_old_config() -> None:
    plain, phased = _env(), _env()
    run_cfg = phased.cfg
    a = torch.zeros(4, 29)
    _, r0, _, _ = plain.step(a)
    _, r1, _, _ = phased.step(a)
    assert torch.equal(r0, r1)
    phased.set_reward_weights({"alive": 2.5})
    assert run_cfg.rewards.alive == 0.0 and phased.cfg.rewards.alive == 2.5  # EvalEnvs built from run_cfg keep it
    for _ in range(3):
        _, r0, _, _ = plain.step(a)
        _, r1, _, _ = phased.step(a)
        assert (r1 - r0).tolist() == pytest.approx([2.5 * phased.dt] * 4, abs=1e-6)  # the same physics, plus the bonus
    assert phased.reward_sums["alive"].tolist() == pytest.approx([3 * 2.5 * phased.dt] * 4)


def test_a_term_switched_off_leaves_the_logged_sums_and_an_unknown_term_is_refused() -> None:
    env = _env()
    assert "feet_slide" in env.reward_sums
    env.set_reward_weights({"feet_slide": 0.0, "track_heading_rate": 3.0})
    assert "feet_slide" not in env.reward_sums and "track_heading_rate" in env.reward_sums
    for _ in range(2):
        env.step(torch.zeros(4, 29))
    assert float(env.reward_sums["track_heading_rate"].sum()) > 0
    with pytest.raises(KeyError, match=re.escape("no reward term named ['alive_bonus']")):
        env.set_reward_weights({"alive_bonus": 1.0})
    assert env.cfg.rewards.track_heading_rate == 3.0  # the refused call changed nothing


def test_phase_switches_once_at_its_first_iteration_and_at_once_on_a_resume_past_it() -> None:
    env = _env()
    phase = Phase(env, PhaseConfig(start_iteration=5, rewards={"alive": 1.0}))
    for it in range(1, 5):
        phase(it)
    assert env.cfg.rewards.alive == 0.0 and not phase.active
    phase(5)
    assert env.cfg.rewards.alive == 1.0 and phase.active
    env.set_reward_weights({"alive": 7.0})
    phase(6)  # once: a later iteration does not re-apply it
    assert env.cfg.rewards.alive == 7.0

    resumed = _env()
    Phase(resumed, PhaseConfig(start_iteration=5, rewards={"alive": 1.0}))(12)
    assert resumed.cfg.rewards.alive == 1.0


@pytest.mark.parametrize("params,message", [
    ({"phase": {"rewards": {"alive": 1.0}}}, "train.phase.start_iteration: is 0 (no phase) but phase rewards are set"),
    ({"phase": {"start_iteration": 10, "rewards": {"alive_bonus": 1.0}}},
     "train.phase.rewards: no reward term named ['alive_bonus']"),
    ({"phase": {"start_iteration": -1}}, "train.phase.start_iteration: must be >= 0"),
])
def test_bad_phase_config_names_the_field(params: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        build(TrainConfig, params, "train")
