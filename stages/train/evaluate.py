"""Fixed-protocol evaluation of a policy on the training env: how long it survives, how well it tracks.

rsl-rl's ``Train/mean_episode_length`` is a biased measure early in training: it averages only the
episodes that have *ended*, so the first iterations see only the shortest ones, and the random
initial episode lengths add early time-outs (the first iteration of a run reads ~11 steps). Here every
env restarts at once and its first episode is followed for ``steps`` control steps, so the policy before
training and after it are measured the same way. Episodes that end during the rollout go through the
env's normal reset (so the curriculum may move those envs' rows, as it does in training).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from shared.sim import ParkourEnv


@dataclass
class Evaluation:
    """Survival and tracking of one policy over one fixed-length rollout of every env."""

    episode_length_steps: float
    """Mean control steps survived, capped at ``steps`` (episodes still running count as ``steps``)."""
    fall_fraction: float
    """Share of envs whose episode terminated (fell, torso contact, out of bounds) within ``steps``."""
    tracking_vel: float
    """Mean velocity-tracking score exp(-|v_cmd - v|^2 / std^2) over the steps survived."""
    steps: int
    """Rollout length (control steps)."""
    num_envs: int
    """Envs rolled out."""
    stochastic: bool
    """Whether actions were sampled (as in training) or the distribution's mean (as deployed)."""


@torch.inference_mode()
def evaluate(env: ParkourEnv, policy: torch.nn.Module, steps: int, stochastic: bool = False) -> Evaluation:
    """Restart every env, roll ``policy`` out for ``steps`` control steps and measure its first episodes."""
    if steps < 1 or steps > env.max_episode_length:
        raise ValueError(f"evaluation steps must be in [1, {int(env.max_episode_length)}] (the episode "
                         f"length), got {steps}")
    obs = env.reset()
    n = env.num_envs
    running = torch.ones(n, dtype=torch.bool, device=env.device)  # [N] first episode still going
    survived = torch.zeros(n, device=env.device)  # [N] steps survived
    fell = torch.zeros(n, dtype=torch.bool, device=env.device)
    track_sum = torch.zeros(n, device=env.device)
    for _ in range(steps):
        actions = policy(obs, stochastic_output=stochastic)
        obs, _, dones, extras = env.step(actions.to(env.device))
        survived += running.float()
        track_sum += torch.where(running, extras["tracking_vel"], torch.zeros_like(track_sum))
        ended = running & dones.bool()
        fell |= ended & ~extras["time_outs"].bool()
        running &= ~ended
        if not running.any():  # every first episode is over: the rest would not change the result
            break
    env.reset()  # leave no half-evaluated episode behind for training or a later evaluation
    return Evaluation(
        episode_length_steps=float(survived.mean()), fall_fraction=float(fell.float().mean()),
        tracking_vel=float((track_sum / survived.clamp(min=1)).mean()), steps=steps, num_envs=n,
        stochastic=stochastic)
