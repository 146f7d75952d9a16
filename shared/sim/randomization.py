"""Domain randomisation (FACTS §5): per-episode draws of friction, base mass and COM, PD gains,
joint offsets and actuator delay, written into per-env model fields; and pushes.

Each function draws for the resetting envs ``ids`` only and writes in place, vectorised.
"""

from __future__ import annotations

import torch

from shared.sim.config import RandomizationConfig


def _uniform(lo: float, hi: float, shape, generator: torch.Generator, device) -> torch.Tensor:
    return lo + (hi - lo) * torch.rand(shape, generator=generator, device=device)


def friction(field: torch.Tensor, nominal: torch.Tensor, ids: torch.Tensor, cfg: RandomizationConfig,
             g: torch.Generator) -> None:
    """geom_friction [N, ngeom, 3]: one sliding coefficient per env on every geom (MuJoCo takes the max)."""
    mu = _uniform(*cfg.friction_range, (len(ids), 1), g, field.device).to(field.dtype)
    field[ids, :, 0] = mu.expand(-1, field.shape[1])
    field[ids, :, 1:] = nominal[:, 1:].to(field.dtype)


def base_mass(field: torch.Tensor, nominal: torch.Tensor, body: int, ids: torch.Tensor, cfg: RandomizationConfig,
              g: torch.Generator) -> None:
    """body_mass [N, nbody]: nominal pelvis mass plus a uniform draw (kg)."""
    field[ids, body] = nominal[body].to(field.dtype) + _uniform(*cfg.base_mass_range, len(ids), g,
                                                                field.device).to(field.dtype)


def base_com(field: torch.Tensor, nominal: torch.Tensor, body: int, ids: torch.Tensor, cfg: RandomizationConfig,
             g: torch.Generator) -> None:
    """body_ipos [N, nbody, 3]: nominal torso COM plus a uniform offset per axis."""
    r = cfg.base_com_range
    field[ids, body] = nominal[body].to(field.dtype) + _uniform(-r, r, (len(ids), 3), g, field.device).to(field.dtype)


def pd_gains(gain: torch.Tensor, bias: torch.Tensor, kp: torch.Tensor, kd: torch.Tensor, ids: torch.Tensor,
             cfg: RandomizationConfig, g: torch.Generator) -> None:
    """Position actuators: gainprm[0] = kp, biasprm[1] = -kp, biasprm[2] = -kd, scaled per env and joint."""
    n, nu = len(ids), kp.shape[0]
    skp = _uniform(*cfg.kp_range, (n, nu), g, gain.device).to(gain.dtype) * kp.to(gain.dtype)
    skd = _uniform(*cfg.kd_range, (n, nu), g, gain.device).to(gain.dtype) * kd.to(gain.dtype)
    gain[ids, :, 0] = skp
    bias[ids, :, 1] = -skp
    bias[ids, :, 2] = -skd


def joint_offsets(offsets: torch.Tensor, ids: torch.Tensor, cfg: RandomizationConfig, g: torch.Generator) -> None:
    """[N, 29] calibration offsets (rad) added to the PD targets: the robot's zero is not the encoder's."""
    r = cfg.joint_offset_range
    offsets[ids] = _uniform(-r, r, (len(ids), offsets.shape[1]), g, offsets.device)


def actuator_delay(delay: torch.Tensor, ids: torch.Tensor, cfg: RandomizationConfig, g: torch.Generator) -> None:
    """[N] long delay (physics steps) before a new PD target applies."""
    lo, hi = cfg.actuator_delay_steps
    delay[ids] = torch.randint(lo, hi + 1, (len(ids),), generator=g, device=delay.device)


def push_velocity(n: int, cfg: RandomizationConfig, g: torch.Generator, device) -> torch.Tensor:
    """[n, 2] xy base velocity kicks (m/s)."""
    return _uniform(-cfg.push_vel_xy, cfg.push_vel_xy, (n, 2), g, device)


def push_interval(n: int, cfg: RandomizationConfig, g: torch.Generator, device) -> torch.Tensor:
    """[n] seconds until the next push."""
    return _uniform(*cfg.push_interval_s, n, g, device)


def ctrl_schedule(previous: torch.Tensor, target: torch.Tensor, delay: torch.Tensor, nstep: int) -> torch.Tensor:
    """[nstep, N, nu] PD targets per physics step: the previous target for the first ``delay`` steps."""
    k = torch.arange(nstep, device=target.device)[:, None, None]
    return torch.where(k < delay[None, :, None], previous[None], target[None])
