"""The fixed-protocol evaluation (stages/train/evaluate.py) on its own envs, and the env's full reset."""

from __future__ import annotations

import torch
from test_sim_env import QUIET, _balance_actions, _lift_left_actions, make_env

from shared.config import build
from shared.sim import EnvConfig
from stages.train.evaluate import EvalEnvs, eval_env_config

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


class Carried(BalancePolicy):
    """Balances and has the base carried at ``speed`` along +x of the base frame (a stand-in walker)."""

    def __init__(self, env, speed: float) -> None:
        super().__init__(env.action_scale)
        self.env, self.speed = env, speed

    def forward(self, obs, stochastic_output: bool = False) -> torch.Tensor:
        from shared.sim.rotations import quat_rotate

        qpos, qvel = self.env.backend.state("qpos"), self.env.backend.state("qvel")
        fwd = quat_rotate(qpos[:, 3:7].float(), torch.tensor([[self.speed, 0.0, 0.0]]).expand(len(qpos), 3))
        qvel[:, :2] = fwd[:, :2].to(qvel.dtype)
        return super().forward(obs, stochastic_output)


def flat_evals(n: int = 3, steps: int = 120, **env) -> EvalEnvs:
    cfg = build(EnvConfig, dict(QUIET, nthread=2, terminations={"torso_contact": False}, **env))
    return EvalEnvs(cfg, None, (0,), n, steps, (0.5, 0.8), seed=7)


def test_eval_env_config_is_a_straight_velocity_protocol() -> None:
    cfg = eval_env_config(dict(QUIET), 5, 500, (0.5, 0.8), seed=3)
    cc = cfg.commands
    assert cfg.num_envs == 5 and cfg.seed == 3 and not cfg.curriculum.enabled
    assert cc.velocity_fraction == 1.0 and cc.standing_fraction == 0.0 and not cc.curriculum
    assert cc.ranges(1.0) == {"lin_vel_x": (0.5, 0.8), "lin_vel_y": (0.0, 0.0), "yaw_rate": (0.0, 0.0)}
    assert cfg.reference_init.probability == 0.0 and cfg.terminations.episode_length_s >= 10.0



def test_both_protocols_judge_falls_by_the_default_terminations() -> None:
    """A config trained with stricter terminations (tilt 0.6 rad, pelvis 0.6 m) is scored on the defaults'
    (1.0 rad, 0.5 m), by train's evaluation and by the distill_eval harness alike."""
    from shared.evaluation import Protocol
    from shared.evaluation.protocol import eval_env_config as harness_env_config

    strict = dict(QUIET, terminations={"max_tilt": 0.6, "min_base_height": 0.6, "joint_limit_ratio": 1.05})
    for tc in (eval_env_config(strict, 2, 100, (0.5, 0.5), seed=0).terminations,
               harness_env_config(strict, Protocol(), {}, 2).terminations):
        assert (tc.max_tilt, tc.min_base_height) == (1.0, 0.5)
        assert tc.joint_limit_ratio == 1.05  # the rest of the training env's terminations stay


def test_falling_standing_and_carried_policies_are_told_apart() -> None:
    ev = flat_evals()
    env = ev.parts[0][0]
    fallen = ev.evaluate(ZeroPolicy(), stochastic=False).types["flat"]
    assert fallen.survival == 0.0 and fallen.episodes == 3
    assert 25 < fallen.episode_length_steps < 120
    balance = BalancePolicy(env.action_scale)
    standing = ev.evaluate(balance, stochastic=True).types["flat"]
    assert standing.survival == 1.0 and standing.episode_length_steps == 120.0
    assert len(balance.calls) == 120 and all(balance.calls)  # the mode reaches the policy every step
    assert abs(standing.speed_ratio) < 0.15 and standing.distance < 0.5
    carried = ev.evaluate(Carried(env, 0.65), stochastic=False).types["flat"]
    # ~0.65 m/s against commands of 0.5-0.8 (dragged, it trips within ~1 s: the figures cover its steps)
    assert 0.6 < carried.speed_ratio < 1.6, carried
    per_step = carried.distance / (carried.episode_length_steps * 0.02)
    assert 0.4 < per_step < 1.0 and carried.tracking > standing.tracking
    back = ev.evaluate(Carried(env, -0.4), stochastic=False).types["flat"]
    assert back.speed_ratio < -0.2, back
    # fixed seeds: the same policy gives the same figures twice
    again = ev.evaluate(Carried(env, 0.65), stochastic=False).types["flat"]
    assert again == carried


class NoisyBalance(BalancePolicy):
    """The stance controller plus, when sampling, noise from torch's global generator (as rsl-rl's Normal)."""

    def forward(self, obs, stochastic_output: bool = False) -> torch.Tensor:
        mean = super().forward(obs, stochastic_output)
        return mean + 0.3 * torch.randn_like(mean) if stochastic_output else mean


def test_sampled_figures_repeat_and_leave_the_global_generator_alone() -> None:
    ev = flat_evals(3, 60)
    policy = NoisyBalance(ev.parts[0][0].action_scale)
    torch.manual_seed(123)
    state = torch.random.get_rng_state()
    first = ev.evaluate(policy, stochastic=True).types["flat"]
    assert torch.equal(torch.random.get_rng_state(), state)  # the training stream is untouched
    torch.manual_seed(456)  # another global state before the second call: the figures must not follow it
    second = ev.evaluate(policy, stochastic=True).types["flat"]
    assert second == first
    mean = ev.evaluate(policy, stochastic=False).types["flat"]
    assert mean != first  # the noise reached the rollout, so the equality above is not vacuous


class LiftLeft(BalancePolicy):
    """The stance controller with the left hip and knee flexed: the left foot leaves the ground."""

    def forward(self, obs, stochastic_output: bool = False) -> torch.Tensor:
        return super().forward(obs, stochastic_output) + _lift_left_actions(self.action_scale)


def test_single_stance_tells_a_lifted_foot_from_standing() -> None:
    """single_stance is the share of alive steps on one foot: 0 for the two-footed stance, most of the
    episode with a foot held up (it tips over within a second, but on one foot)."""
    ev = flat_evals()
    env = ev.parts[0][0]
    standing = ev.evaluate(BalancePolicy(env.action_scale), stochastic=False).types["flat"]
    assert standing.single_stance == 0.0 and standing.survival == 1.0
    lifted = ev.evaluate(LiftLeft(env.action_scale), stochastic=False).types["flat"]
    assert lifted.single_stance > 0.6, lifted
    assert lifted.episode_length_steps < 120
    assert 0.0 <= lifted.single_stance <= 1.0


def test_evaluation_never_touches_the_training_env() -> None:
    train = make_env(4, curriculum={"max_init_level": 1}, terrain={"flat_rows": 2, "flat_cols": 2})
    for _ in range(5):
        train.step(torch.zeros(4, 29))
    level, steps = train.level.clone(), train.episode_length_buf.clone()
    sums = {k: v.clone() for k, v in train.reward_sums.items()}
    ev = flat_evals(2, 40)
    ev.evaluate(ZeroPolicy(), stochastic=False)
    assert torch.equal(train.level, level) and torch.equal(train.episode_length_buf, steps)
    assert all(torch.equal(train.reward_sums[k], v) for k, v in sums.items())
    assert ev.parts[0][0] is not train


def test_reset_restarts_every_env_and_drops_partial_sums() -> None:
    env = make_env(2)
    for _ in range(5):
        env.step(torch.zeros(2, 29))
    assert (env.episode_length_buf == 5).all() and env.reward_sums["track_lin_vel"].abs().sum() > 0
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
