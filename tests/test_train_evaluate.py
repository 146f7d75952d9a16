"""The fixed-protocol evaluation (stages/train/evaluate.py) and the env's full reset."""

from __future__ import annotations

import pytest
import torch
from test_sim_env import _balance_actions, make_env

from stages.train.evaluate import evaluate

torch.set_num_threads(1)


class ZeroPolicy(torch.nn.Module):
    """Holds the default pose (pure PD), which falls in about a second."""

    def forward(self, obs, stochastic_output: bool = False) -> torch.Tensor:
        return torch.zeros(obs["policy"].shape[0], 29)


class BalancePolicy(torch.nn.Module):
    """The hand-written stance controller of test_sim_env, which stands for 5 s on flat ground."""

    def __init__(self, action_scale: torch.Tensor) -> None:
        super().__init__()
        self.action_scale = action_scale
        self.calls: list[bool] = []

    def forward(self, obs, stochastic_output: bool = False) -> torch.Tensor:
        self.calls.append(stochastic_output)
        return _balance_actions(obs["policy"], self.action_scale)


def test_falling_and_standing_policies_are_told_apart() -> None:
    env = make_env(3, terminations={"torso_contact": False})
    fallen = evaluate(env, ZeroPolicy(), steps=200)
    assert fallen.fall_fraction == 1.0
    assert 25 < fallen.episode_length_steps < 150  # it stands for a moment, then tips over
    assert 0.0 <= fallen.tracking_vel <= 1.0 and fallen.num_envs == 3 and not fallen.stochastic

    balance = BalancePolicy(env.action_scale)
    standing = evaluate(env, balance, steps=120, stochastic=True)
    assert standing.fall_fraction == 0.0 and standing.episode_length_steps == 120.0
    assert len(balance.calls) == 120 and all(balance.calls)  # the mode reaches the policy every step
    # the rollout leaves every env at the start of a fresh episode
    assert (env.episode_length_buf == 0).all()


def test_fall_stops_the_rollout_early_and_counts_only_first_episodes() -> None:
    env = make_env(2, terminations={"torso_contact": False})
    calls = []

    class Counting(ZeroPolicy):
        def forward(self, obs, stochastic_output: bool = False) -> torch.Tensor:
            calls.append(1)
            return super().forward(obs, stochastic_output)

    e = evaluate(env, Counting(), steps=1000)
    # both robots fall within 3 s, so the loop stops long before 1000 steps and the restarted
    # episodes after a fall add nothing to the mean
    assert len(calls) < 150 and e.episode_length_steps <= len(calls)


def test_bad_step_counts_are_refused() -> None:
    env = make_env(1)
    with pytest.raises(ValueError, match=r"evaluation steps must be in \[1, 1000\]"):
        evaluate(env, ZeroPolicy(), steps=0)
    with pytest.raises(ValueError, match="got 1001"):
        evaluate(env, ZeroPolicy(), steps=1001)


def test_reset_restarts_every_env_and_drops_partial_sums() -> None:
    env = make_env(2)
    for _ in range(5):
        env.step(torch.zeros(2, 29))
    assert (env.episode_length_buf == 5).all() and env.reward_sums["alive"].abs().sum() > 0
    obs = env.reset()
    assert (env.episode_length_buf == 0).all()
    assert all(float(v.abs().sum()) == 0.0 for v in env.reward_sums.values())
    assert float(env.metrics.steps.sum()) == 0.0
    assert obs is env.get_observations() and obs["policy"].shape == (2, 8 * 96)


def test_env_calls_mix_with_and_without_inference_mode() -> None:
    """rsl-rl steps the env inside inference mode; reset/step afterwards outside it must still work."""
    env = make_env(2)
    with torch.inference_mode():
        for _ in range(3):
            env.step(torch.zeros(2, 29))
    env.reset()  # zeroes reward sums created inside inference mode
    obs, rew, dones, _ = env.step(torch.zeros(2, 29))
    assert obs["policy"].shape == (2, 8 * 96) and torch.isfinite(rew).all()
    assert (env.episode_length_buf == 1).all()
