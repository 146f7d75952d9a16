"""Reward terms (FACTS §5): each a small plain function of batched tensors returning [N].

``TERMS`` maps each config weight name to its function applied to an ``MdpState``; the env
sums weight x value x control dt over the terms with a non-zero weight.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from shared.sim.config import RewardConfig
from shared.sim.state import MdpState


def track_lin_vel(cmd_xy: torch.Tensor, vel_xy: torch.Tensor, std: float) -> torch.Tensor:
    """exp(-|cmd - v|^2 / std^2) of the base xy velocity (base frame)."""
    return torch.exp(-((cmd_xy - vel_xy) ** 2).sum(-1) / std**2)


def track_ang_vel(cmd_wz: torch.Tensor, wz: torch.Tensor, std: float) -> torch.Tensor:
    """exp(-(cmd - w_z)^2 / std^2) of the base yaw rate."""
    return torch.exp(-((cmd_wz - wz) ** 2) / std**2)


def alive(terminated: torch.Tensor) -> torch.Tensor:
    """1 for envs that did not terminate this step."""
    return (~terminated).float()


def feet_air_time(first_contact: torch.Tensor, air_time: torch.Tensor, moving: torch.Tensor,
                  threshold: float) -> torch.Tensor:
    """Sum over feet touching down of (air time - threshold), only while commanded to move."""
    return ((air_time - threshold) * first_contact.float()).sum(-1) * moving.float()


def feet_slide(contact: torch.Tensor, foot_vel_xy: torch.Tensor) -> torch.Tensor:
    """Sum over feet in contact of their horizontal speed (penalised)."""
    return (foot_vel_xy.norm(dim=-1) * contact.float()).sum(-1)


def flat_orientation(projected_gravity: torch.Tensor) -> torch.Tensor:
    """Squared xy of the gravity direction in the base frame (0 when upright)."""
    return (projected_gravity[:, :2] ** 2).sum(-1)


def action_rate(action: torch.Tensor, last_action: torch.Tensor) -> torch.Tensor:
    """Squared change of the action between steps."""
    return ((action - last_action) ** 2).sum(-1)


def joint_limits(q: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor) -> torch.Tensor:
    """Sum of the amounts (rad) by which joints lie outside the soft limits."""
    return ((lower - q).clamp(min=0) + (q - upper).clamp(min=0)).sum(-1)


def torques(tau: torch.Tensor) -> torch.Tensor:
    """Sum of squared actuator torques."""
    return (tau**2).sum(-1)


def joint_acc(qacc: torch.Tensor) -> torch.Tensor:
    """Sum of squared joint accelerations."""
    return (qacc**2).sum(-1)


def undesired_contacts(force: torch.Tensor, threshold: float) -> torch.Tensor:
    """Number of the given bodies [N, B] touching with more than ``threshold`` newtons."""
    return (force > threshold).float().sum(-1)


def stand_still(q_rel: torch.Tensor, standing: torch.Tensor) -> torch.Tensor:
    """|q - q_default|_1 while the command is to stand."""
    return q_rel.abs().sum(-1) * standing.float()


RewardTerm = Callable[[MdpState, RewardConfig, dict], torch.Tensor]

TERMS: dict[str, RewardTerm] = {
    "track_lin_vel": lambda s, c, x: track_lin_vel(s.command[:, :2], s.base_lin_vel[:, :2], c.tracking_std),
    "track_ang_vel": lambda s, c, x: track_ang_vel(s.command[:, 2], s.base_ang_vel[:, 2], c.tracking_std),
    "alive": lambda s, c, x: alive(x["terminated"]),
    "feet_air_time": lambda s, c, x: feet_air_time(s.foot_first_contact, s.foot_air_time, ~s.standing,
                                                   c.air_time_threshold),
    "feet_slide": lambda s, c, x: feet_slide(s.foot_contact, s.foot_vel_xy),
    "flat_orientation": lambda s, c, x: flat_orientation(s.projected_gravity),
    "action_rate": lambda s, c, x: action_rate(s.action, s.last_action),
    "joint_limits": lambda s, c, x: joint_limits(s.joint_pos, x["soft_lower"], x["soft_upper"]),
    "torques": lambda s, c, x: torques(s.torques),
    "joint_acc": lambda s, c, x: joint_acc(s.joint_acc),
    "undesired_contacts": lambda s, c, x: undesired_contacts(s.contact_force[:, x["undesired_bodies"]],
                                                             x["contact_threshold"]),
    "stand_still": lambda s, c, x: stand_still(s.joint_pos_rel, s.standing),
}
"""Config weight name -> term. ``x`` carries the env constants and this step's terminations."""


def compute(s: MdpState, cfg: RewardConfig, extra: dict, dt: float) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Total reward [N] and each weighted term [N] (weight x value x dt), terms with weight 0 skipped."""
    total = torch.zeros(s.base_pos.shape[0], device=s.base_pos.device)
    parts = {}
    for name, weight in cfg.weights().items():
        if weight == 0.0:
            continue
        value = TERMS[name](s, cfg, extra) * (weight * dt)
        parts[name] = value
        total = total + value
    return total, parts
