"""Behaviour-cloning warm start of the actor from the reference clips (issue 13's sample-efficiency lever).

Before PPO, the actor regresses the action that makes the PD track the next reference frame,
a_t = (q_ref[t+1] - q_default + offset) / action_scale, on observations of the reference itself:
the env is set to each clip frame kinematically (``ParkourEnv.replay_reference``), so the history,
the depth image and the observation noise are the env's own. The command is the clip's own base
velocity averaged over ``command_window_s``. Models with a prediction head also regress
ŝ_{t+1:t+2} onto the real next AMP states, in reference-std units (as L_pred).

The replay runs on a flat env of its own: the training env, its curriculum and its metrics are
untouched. PPO then starts from a policy that already steps like the clips and has to learn balance,
instead of discovering a gait from noise.
"""

from __future__ import annotations

import time

import torch
from torch import nn

from shared import amp_state
from shared.sim import ParkourEnv
from shared.sim.commands import zero_small
from shared.sim.reference_init import ReferenceStates
from shared.sim.rotations import quat_rotate_inverse
from stages.train.config import WarmStartConfig


def clip_commands(ref: ReferenceStates, window: int) -> torch.Tensor:
    """[F, 3] (vx, vy, yaw rate) of each frame: the base velocity averaged over ``window`` frames of its clip."""
    vel = torch.cat([ref.base_lin_vel[:, :2], ref.base_ang_vel[:, 2:3]], dim=-1)  # [F, 3]
    out = torch.empty_like(vel)
    half = max(window // 2, 0)
    for c in torch.unique(ref.clip).tolist():
        idx = (ref.clip == c).nonzero(as_tuple=False).flatten()
        v = vel[idx]
        csum = torch.cat([torch.zeros(1, 3, device=v.device), v.cumsum(0)])
        i = torch.arange(len(v), device=v.device)
        lo, hi = (i - half).clamp(min=0), (i + half + 1).clamp(max=len(v))
        out[idx] = (csum[hi] - csum[lo]) / (hi - lo)[:, None]
    return out


def expert_action(ref: ReferenceStates, frames: torch.Tensor, env: ParkourEnv) -> torch.Tensor:
    """[N, 29] the action whose PD target is frame ``frames``' joint angles (as the encoders read them)."""
    return (ref.joint_pos[frames] - env.default_joint_pos + env.joint_offsets) / env.action_scale


class ReferenceReplay:
    """Each env walks through a reference window frame by frame and jumps to a new one at its end."""

    def __init__(self, ref: ReferenceStates, env: ParkourEnv, cfg: WarmStartConfig, generator: torch.Generator):
        self.ref, self.env, self.g = ref, env, generator
        self.length = max(int(round(cfg.window_s * ref.fps)), 1)
        # +3: the label (t+1) and the prediction targets (t+1, t+2) stay inside the clip
        self.starts = ref.window_starts(self.length + 3, cfg.kinds)
        self.commands = zero_small(clip_commands(ref, max(int(round(cfg.command_window_s * ref.fps)), 1)),
                                   env.cfg.commands.stand_threshold)
        n = env.num_envs
        self.origin = self._draw(n)
        # envs start at different points of their windows, so the jumps do not come all at once
        self.offset = torch.randint(0, self.length, (n,), generator=generator, device=self.origin.device)
        self.fresh = torch.ones(n, dtype=torch.bool, device=self.origin.device)

    def _draw(self, k: int) -> torch.Tensor:
        pick = torch.randint(0, len(self.starts), (k,), generator=self.g, device=self.starts.device)
        return self.starts[pick]

    def step(self) -> tuple[object, torch.Tensor, torch.Tensor]:
        """(observation TensorDict, expert action [N, 29], real next AMP states [N, 2, 67]) of the current frames."""
        ref, env = self.ref, self.env
        f = self.origin + self.offset
        obs = env.replay_reference(ref, f, self.origin, self.commands[f], expert_action(ref, f, env), self.fresh)
        label = expert_action(ref, f + 1, env)
        future = torch.stack([self._amp(f + 1), self._amp(f + 2)], dim=1)
        self.offset += 1
        done = self.offset >= self.length
        self.fresh = done.clone()
        if done.any():
            self.origin[done] = self._draw(int(done.sum()))
            self.offset[done] = 0
        return obs, label, future

    def _amp(self, f: torch.Tensor) -> torch.Tensor:
        r = self.ref
        gravity = _projected_gravity(r.tilt[f])
        return amp_state.amp_state(gravity, r.joint_pos[f] - self.env.default_joint_pos, r.joint_vel[f],
                                   r.base_lin_vel[f], r.base_ang_vel[f])


def _projected_gravity(quat: torch.Tensor) -> torch.Tensor:
    """[F, 3] gravity in the base frame of orientations ``quat`` [F, 4] (w x y z)."""
    down = torch.tensor([0.0, 0.0, -1.0], device=quat.device).expand(len(quat), 3)
    return quat_rotate_inverse(quat, down)


def warm_start(actor: nn.Module, env: ParkourEnv, ref: ReferenceStates, cfg: WarmStartConfig,
               seed: int = 0) -> dict[str, float]:
    """Behaviour-clone ``actor`` on ``env``'s replay of ``ref``; returns its figures (flat, named)."""
    g = torch.Generator(device=env.device).manual_seed(seed)
    replay = ReferenceReplay(ref, env, cfg, g)
    opt = torch.optim.Adam([p for p in actor.parameters() if p.requires_grad], lr=cfg.learning_rate)
    predicts = bool(getattr(actor, "predicts_future", False)) and cfg.prediction_coef > 0
    # the prediction head's targets in reference-std units, as L_pred weighs them
    all_amp = replay._amp(torch.arange(len(ref), device=ref.height.device))
    scale = all_amp.std(0).clamp_min(0.05)
    losses, pred_losses = [], []
    t0 = time.perf_counter()
    actor.train()
    for _ in range(cfg.steps):
        obs, label, future = replay.step()
        obs = obs.clone()  # out of inference mode: the autograd graph saves it
        actor.update_normalization(obs)
        mean = actor(obs)  # [N, 29] the distribution's mean
        action_loss = (mean - label).pow(2).mean()
        loss = action_loss
        if predicts:
            pred = actor.predicted_states  # [N, 2, 67]
            pred_loss = ((pred - future) / scale).pow(2).sum(-1).mean()
            pred_losses.append(float(pred_loss.detach()))
            loss = loss + cfg.prediction_coef * pred_loss
        opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(actor.parameters(), 1.0)
        opt.step()
        losses.append(float(action_loss.detach()))
    k = max(len(losses) // 10, 1)
    out = {"warm_start_steps": float(cfg.steps), "warm_start_samples": float(cfg.steps * env.num_envs),
           "warm_start_s": time.perf_counter() - t0,
           "warm_start_action_mse_first": sum(losses[:k]) / k, "warm_start_action_mse_last": sum(losses[-k:]) / k}
    if pred_losses:
        out |= {"warm_start_prediction_first": sum(pred_losses[:k]) / k,
                "warm_start_prediction_last": sum(pred_losses[-k:]) / k}
    return out
