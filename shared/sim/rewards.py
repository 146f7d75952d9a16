"""Reward terms (FACTS §5, §5b): each a small plain function of batched tensors returning [N].

``TERMS`` maps each config weight name to its function applied to an ``MdpState``; the env
sums weight x value x control dt over the terms with a non-zero weight.
"""

from __future__ import annotations

import re
from collections.abc import Callable

import torch

from shared.g1 import DEFAULT_BASE_HEIGHT, JOINT_NAMES
from shared.sim.config import RewardConfig
from shared.sim.state import MdpState


def _joints(pattern: str) -> torch.Tensor:
    return torch.tensor([i for i, n in enumerate(JOINT_NAMES) if re.fullmatch(pattern, n)])


HIP_DEVIATION_JOINTS = _joints(r"(left|right)_hip_(yaw|roll)_joint")
"""Indices of the hip yaw and roll joints (the joint_deviation_hip term)."""
WAIST_JOINTS = _joints(r"waist_(yaw|roll|pitch)_joint")
"""Indices of the waist joints."""
ARM_JOINTS = _joints(r"(left|right)_(shoulder_(pitch|roll|yaw)|elbow|wrist_(roll|pitch|yaw))_joint")
"""Indices of the arm joints."""


def track_lin_vel(cmd_xy: torch.Tensor, vel_xy: torch.Tensor, std: float) -> torch.Tensor:
    """exp(-|cmd - v|^2 / std^2) of the base xy velocity (base frame)."""
    return torch.exp(-((cmd_xy - vel_xy) ** 2).sum(-1) / std**2)


def velocity_progress(cmd_xy: torch.Tensor, vel_xy: torch.Tensor, min_speed: float) -> torch.Tensor:
    """min(v . c_hat, |c|) / |c| of the base xy velocity, for commands of at least ``min_speed``; else 0."""
    speed = cmd_xy.norm(dim=-1)
    along = (vel_xy * cmd_xy).sum(-1) / speed.clamp_min(1e-6)
    return torch.where(speed >= min_speed, torch.minimum(along, speed) / speed.clamp_min(1e-6),
                       torch.zeros_like(speed))


def track_ang_vel(cmd_wz: torch.Tensor, wz: torch.Tensor, std: float) -> torch.Tensor:
    """exp(-(cmd - w_z)^2 / std^2) of the base yaw rate."""
    return torch.exp(-((cmd_wz - wz) ** 2) / std**2)


def track_heading_rate(cmd_wz: torch.Tensor, heading_rate: torch.Tensor, std: float) -> torch.Tensor:
    """exp(-(cmd - heading rate)^2 / std^2): the net turn over the heading window, not the gait's yaw sway."""
    return torch.exp(-((cmd_wz - heading_rate) ** 2) / std**2)


def goal_heading(heading_error: torch.Tensor, goal_speed: torch.Tensor) -> torch.Tensor:
    """exp(-|bearing of the goal|) while steering to a goal (Extreme Parkour's ``tracking_yaw``); else 0."""
    return torch.exp(-heading_error.abs()) * (goal_speed > 0).float()


def goal_velocity(velocity: torch.Tensor, goal_speed: torch.Tensor) -> torch.Tensor:
    """min(v . goal direction, limit) / limit while steering to a goal (Extreme Parkour's ``tracking_goal_vel``)."""
    steering = goal_speed > 0
    ratio = torch.minimum(velocity, goal_speed) / goal_speed.clamp_min(1e-6)
    return torch.where(steering, ratio, torch.zeros_like(ratio))


def alive(terminated: torch.Tensor) -> torch.Tensor:
    """1 for envs that did not terminate this step."""
    return (~terminated).float()


def termination(terminated: torch.Tensor) -> torch.Tensor:
    """1 on the step an env terminates (a fall; time-outs are not terminations)."""
    return terminated.float()


def feet_air_time(foot_contact: torch.Tensor, mode_time: torch.Tensor, moving: torch.Tensor,
                  threshold: float) -> torch.Tensor:
    """In single stance, the shorter of the feet's current air/contact times (capped), while moving; >= 0."""
    single = foot_contact.sum(-1) == 1
    t = torch.where(single[:, None], mode_time, torch.zeros_like(mode_time)).amin(-1)
    return t.clamp(max=threshold) * (single & moving).float()


def feet_clearance(foot_height: torch.Tensor, moving: torch.Tensor, cap: float) -> torch.Tensor:
    """The feet's height difference above the terrain (capped), while moving; >= 0."""
    return (foot_height[:, 0] - foot_height[:, 1]).abs().clamp(max=cap) * moving.float()


def gait_stance(phase: torch.Tensor, stance_fraction: float) -> torch.Tensor:
    """[N, 2] bool: the gait clock's stance of the left foot (phase < fraction) and the right (half a cycle later)."""
    legs = torch.stack([phase, (phase + 0.5) % 1.0], dim=-1)
    return legs < stance_fraction


def gait_contact(foot_contact: torch.Tensor, phase: torch.Tensor, stance_fraction: float,
                 moving: torch.Tensor) -> torch.Tensor:
    """Share of the feet whose contact matches the gait clock's stance, while moving; in [0, 1]."""
    match = (foot_contact == gait_stance(phase, stance_fraction)).float().mean(-1)
    return match * moving.float()


def gait_clearance(foot_height: torch.Tensor, phase: torch.Tensor, stance_fraction: float, moving: torch.Tensor,
                   cap: float) -> torch.Tensor:
    """Height of the clock's swing foot above its stance foot (clipped to +-cap; 0 in double support), while moving."""
    stance = gait_stance(phase, stance_fraction)
    lead = (foot_height[:, 0] - foot_height[:, 1]).clamp(-cap, cap)  # > 0: the left foot is higher
    sign = (~stance[:, 0] & stance[:, 1]).float() - (stance[:, 0] & ~stance[:, 1]).float()  # +1 left swings, -1 right
    return lead * sign * moving.float()


def feet_swing_height(foot_height: torch.Tensor, foot_contact: torch.Tensor, target: float) -> torch.Tensor:
    """Sum over the feet in the air of (height above the terrain - target)^2 (penalised)."""
    return ((foot_height - target) ** 2 * (~foot_contact).float()).sum(-1)


def feet_slide(contact: torch.Tensor, foot_vel_xy: torch.Tensor) -> torch.Tensor:
    """Sum over feet in contact of their horizontal speed (penalised)."""
    return (foot_vel_xy.norm(dim=-1) * contact.float()).sum(-1)


def flat_orientation(projected_gravity: torch.Tensor) -> torch.Tensor:
    """Squared xy of the gravity direction in the base frame (0 when upright)."""
    return (projected_gravity[:, :2] ** 2).sum(-1)


def lin_vel_z(base_lin_vel: torch.Tensor) -> torch.Tensor:
    """Squared vertical base speed."""
    return base_lin_vel[:, 2] ** 2


def ang_vel_xy(base_ang_vel: torch.Tensor) -> torch.Tensor:
    """Squared roll and pitch rates."""
    return (base_ang_vel[:, :2] ** 2).sum(-1)


def base_height(base_z: torch.Tensor, terrain_z: torch.Tensor, target: float) -> torch.Tensor:
    """Squared error of the base height above the terrain from ``target``."""
    return (base_z - terrain_z - target) ** 2


def joint_deviation(q_rel: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
    """|q - q_default|_1 over ``joints``."""
    return q_rel[:, joints.to(q_rel.device)].abs().sum(-1)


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


def stand_still(q_rel: torch.Tensor, moving: torch.Tensor) -> torch.Tensor:
    """|q - q_default|_1 while the command is below the stand threshold."""
    return q_rel.abs().sum(-1) * (~moving).float()


def stand_drift(base_lin_vel_xy: torch.Tensor, moving: torch.Tensor) -> torch.Tensor:
    """|v_xy| of the base while the command is below the stand threshold."""
    return base_lin_vel_xy.norm(dim=-1) * (~moving).float()


RewardTerm = Callable[[MdpState, RewardConfig, dict], torch.Tensor]

TERMS: dict[str, RewardTerm] = {
    "track_lin_vel": lambda s, c, x: track_lin_vel(s.command[:, :2], s.base_lin_vel[:, :2], c.tracking_std),
    "velocity_progress": lambda s, c, x: velocity_progress(s.command[:, :2], s.base_lin_vel[:, :2],
                                                           c.progress_min_speed),
    "track_ang_vel": lambda s, c, x: track_ang_vel(s.command[:, 2], s.base_ang_vel[:, 2], c.tracking_std),
    "track_heading_rate": lambda s, c, x: track_heading_rate(s.command[:, 2], s.heading_rate, c.tracking_std),
    "goal_heading": lambda s, c, x: goal_heading(s.goal_heading_error, s.goal_speed),
    "goal_velocity": lambda s, c, x: goal_velocity(s.goal_velocity, s.goal_speed),
    "alive": lambda s, c, x: alive(x["terminated"]),
    "termination": lambda s, c, x: termination(x["terminated"]),
    "feet_air_time": lambda s, c, x: feet_air_time(s.foot_contact, s.foot_mode_time, s.moving, c.air_time_threshold),
    "feet_clearance": lambda s, c, x: feet_clearance(s.foot_height, s.moving, c.clearance_cap),
    "gait_contact": lambda s, c, x: gait_contact(s.foot_contact, s.gait_phase, x["stance_fraction"], s.moving),
    "gait_clearance": lambda s, c, x: gait_clearance(s.foot_height, s.gait_phase, x["stance_fraction"], s.moving,
                                                     c.clearance_cap),
    "feet_swing_height": lambda s, c, x: feet_swing_height(s.foot_height, s.foot_contact, c.swing_height_target),
    "feet_slide": lambda s, c, x: feet_slide(s.foot_contact, s.foot_vel_xy),
    "flat_orientation": lambda s, c, x: flat_orientation(s.projected_gravity),
    "lin_vel_z": lambda s, c, x: lin_vel_z(s.base_lin_vel),
    "ang_vel_xy": lambda s, c, x: ang_vel_xy(s.base_ang_vel),
    "base_height": lambda s, c, x: base_height(s.base_pos[:, 2], s.terrain_height, DEFAULT_BASE_HEIGHT
                                               if c.base_height_target is None else c.base_height_target),
    "action_rate": lambda s, c, x: action_rate(s.action, s.last_action),
    "joint_limits": lambda s, c, x: joint_limits(s.joint_pos, x["soft_lower"], x["soft_upper"]),
    "torques": lambda s, c, x: torques(s.torques),
    "joint_acc": lambda s, c, x: joint_acc(s.joint_acc),
    "undesired_contacts": lambda s, c, x: undesired_contacts(s.contact_force[:, x["undesired_bodies"]],
                                                             x["contact_threshold"]),
    "stand_still": lambda s, c, x: stand_still(s.joint_pos_rel, s.moving),
    "stand_drift": lambda s, c, x: stand_drift(s.base_lin_vel[:, :2], s.moving),
    "joint_deviation_hip": lambda s, c, x: joint_deviation(s.joint_pos_rel, HIP_DEVIATION_JOINTS),
    "joint_deviation_waist": lambda s, c, x: joint_deviation(s.joint_pos_rel, WAIST_JOINTS),
    "joint_deviation_arms": lambda s, c, x: joint_deviation(s.joint_pos_rel, ARM_JOINTS),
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
