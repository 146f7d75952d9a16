"""Assistive support while training: a spring-damper that holds the pelvis up and upright, annealed away.

Balance is what PPO learns slowest here: for hundreds of iterations the episodes end in falls within
2 s, so the gait and the command tracking get few samples. With the support (the curriculum of Yu,
Turk and Liu 2018) the early episodes run long, and the policy learns to step and track while the
support still catches it; the support then fades linearly to nothing (``train.assist.anneal_iterations``),
so the policy ends up balancing on its own before training ends.

The wrench acts on the pelvis, is held over each control step and is not read as contact
(``ParkourEnv.support``). Only the train stage's own env gets it: evaluation, distillation and deploy
build their envs from ``train_cfg.json``'s env config, which has no support.
"""

from __future__ import annotations

import torch

from shared.sim import ParkourEnv
from shared.sim.rotations import quat_rotate
from stages.train.config import AssistConfig


def anneal(iteration: float, start: int, end: int) -> float:
    """Support level in [0, 1]: 1 up to ``start``, 0 from ``end``, linear between."""
    if iteration <= start:
        return 1.0
    if iteration >= end:
        return 0.0
    return (end - iteration) / (end - start)


def lift_force(height: torch.Tensor, vz: torch.Tensor, cfg: AssistConfig, weight: float) -> torch.Tensor:
    """[N] upward force (N) of the one-sided vertical spring: pushes only while the pelvis is below ``cfg.height``."""
    f = cfg.height_kp * (cfg.height - height) - cfg.height_kd * vz
    below = height < cfg.height
    return torch.where(below, f.clamp(0.0, cfg.max_lift * weight), torch.zeros_like(f))


def upright_torque(up: torch.Tensor, omega: torch.Tensor, cfg: AssistConfig) -> torch.Tensor:
    """[N, 3] world torque turning the body's up axis ``up`` [N, 3] back to vertical, damped on the roll and
    pitch rate of ``omega`` [N, 3] (world frame); no yaw torque."""
    z = torch.tensor([0.0, 0.0, 1.0], device=up.device, dtype=up.dtype).expand_as(up)
    # up x z: along the axis that turns up onto z, |.| = sin(tilt)
    horizontal = omega * torch.tensor([1.0, 1.0, 0.0], device=omega.device, dtype=omega.dtype)
    return cfg.tilt_kp * torch.cross(up, z, dim=-1) - cfg.tilt_kd * horizontal


class Support:
    """``ParkourEnv.support`` of the train stage: the pelvis wrench at the scheduled level.

    The level follows the iteration, counted from the env steps this object has seen (one per
    ``ParkourEnv.step``) plus ``first_iteration`` (a resumed run continues the schedule). Under
    ``cfg.advance_episode_s`` it is also paced by the training episodes: it drops by ``cfg.level_step``
    only after an iteration whose episodes lasted long enough, estimated from the envs reset in it
    (N x T env steps over the resets), and ``pace`` (checkpointed) carries that part across a resume.
    """

    def __init__(self, env: ParkourEnv, cfg: AssistConfig, steps_per_iteration: int, first_iteration: int = 0,
                 pace: float = 1.0):
        self.cfg, self.steps_per_iteration = cfg, steps_per_iteration
        self.steps = first_iteration * steps_per_iteration
        self.body = env.pelvis_id
        self.weight = float(env.model.body_subtreemass[env.pelvis_id] * abs(env.model.opt.gravity[2]))
        """The robot's weight (N), from the model's mass and gravity."""
        self.pace = pace
        """The adaptive part of the level (1 without ``advance_episode_s``)."""
        self.level = min(pace, anneal(first_iteration, *cfg.anneal_iterations))
        """Support level of the last step, in [0, 1]."""
        self._resets = torch.zeros((), dtype=torch.long, device=env.device)
        self.cost: torch.Tensor | None = None
        """[N] reward charged per second for the last step's help (``cfg.cost``), None when 0."""

    def _advance(self, env: ParkourEnv) -> None:
        """Count the envs reset by the last step; at an iteration's end, drop the pace if its episodes were long."""
        if self.cfg.advance_episode_s is None:
            return
        self._resets += (env.episode_length_buf == 0).sum()  # on the device: read once per iteration, below
        if self.steps % self.steps_per_iteration:
            return
        resets = int(self._resets)
        if self.steps:  # an iteration just ended: its mean episode length from the hazard of a reset
            steps = env.num_envs * self.steps_per_iteration
            episode_s = steps / resets * env.dt if resets else float("inf")
            if episode_s >= self.cfg.advance_episode_s:
                self.pace = max(self.pace - self.cfg.level_step, 0.0)
        self._resets.zero_()

    def __call__(self, env: ParkourEnv) -> tuple[int, torch.Tensor]:
        self._advance(env)
        self.level = min(self.pace, anneal(self.steps / self.steps_per_iteration, *self.cfg.anneal_iterations))
        self.steps += 1
        qpos, qvel = env.backend.state("qpos"), env.backend.state("qvel")
        n = len(qpos)
        if self.level == 0.0:
            self.cost = None
            return self.body, torch.zeros(n, 6, dtype=qpos.dtype, device=qpos.device)
        qpos, qvel = qpos.float(), qvel.float()
        quat = qpos[:, 3:7]
        height = qpos[:, 2] - env.hmap.height_at(qpos[:, :2])
        up = quat_rotate(quat, torch.tensor([0.0, 0.0, 1.0], device=qpos.device).expand(n, 3))
        omega = quat_rotate(quat, qvel[:, 3:6])  # the free joint's angular velocity is in the body frame
        wrench = torch.zeros(n, 6, device=qpos.device)
        wrench[:, 2] = lift_force(height, qvel[:, 2], self.cfg, self.weight)
        wrench[:, 3:] = upright_torque(up, omega, self.cfg)
        wrench = self.level * wrench
        if self.cfg.cost > 0:
            help_ = wrench[:, 3:].norm(dim=-1) / max(self.cfg.tilt_kp, 1e-9) + wrench[:, 2] / self.weight
            self.cost = self.cfg.cost * help_
        return self.body, wrench
