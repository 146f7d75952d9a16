"""Velocity commands: goal-directed toward the tile's goals, or joystick-like (FACTS §5).

Goal mode: v_cmd = position_gain x (goal - base) in the base yaw frame, forward speed clipped to
a per-env limit drawn from ``lin_vel_x`` (resampled every 8-12 s), yaw rate = yaw_gain x heading
error; a goal within ``goal_radius`` is reached and the next one (if any) becomes current.
Velocity mode: (vx, vy, yaw rate) drawn uniformly from the ranges of the command curriculum's
level, resampled every 8-12 s. A share ``standing_fraction`` of episodes gets a zero command
throughout, a share ``stop_fraction`` of the velocity resamples commands zero (a stop mid-episode), and
any command below ``stand_threshold`` is zeroed (a stand command).
"""

from __future__ import annotations

import torch

from shared.sim.config import CommandConfig
from shared.sim.rotations import wrap_to_pi


def goal_command(base_xy: torch.Tensor, base_yaw: torch.Tensor, goal_xy: torch.Tensor, speed_limit: torch.Tensor,
                 cfg: CommandConfig) -> torch.Tensor:
    """[N, 3] (vx, vy, yaw rate) in the base frame toward goal_xy [N, 2]."""
    err = goal_xy - base_xy
    c, s = torch.cos(base_yaw), torch.sin(base_yaw)
    ex = c * err[:, 0] + s * err[:, 1]
    ey = -s * err[:, 0] + c * err[:, 1]
    vx = torch.minimum((cfg.position_gain * ex).clamp(min=0.0), speed_limit)
    vy = (cfg.position_gain * ey).clamp(-cfg.lin_vel_y_max, cfg.lin_vel_y_max)
    wz = (cfg.yaw_gain * wrap_to_pi(torch.atan2(ey, ex))).clamp(-cfg.yaw_rate_max, cfg.yaw_rate_max)
    return torch.stack([vx, vy, wz], dim=-1)


def sample_speed_limit(n: int, cfg: CommandConfig, generator: torch.Generator, device) -> torch.Tensor:
    """[n] forward speed limits drawn uniformly from ``lin_vel_x``."""
    lo, hi = cfg.lin_vel_x
    return lo + (hi - lo) * torch.rand(n, generator=generator, device=device)


def sample_resample_time(n: int, cfg: CommandConfig, generator: torch.Generator, device) -> torch.Tensor:
    """[n] seconds until the next speed-limit resample."""
    lo, hi = cfg.resample_s
    return lo + (hi - lo) * torch.rand(n, generator=generator, device=device)


def advance_goals(base_xy: torch.Tensor, goals: torch.Tensor, goal_index: torch.Tensor, num_goals: torch.Tensor,
                  radius: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(new goal index [N], all goals reached [N] bool) after checking the current goal [N, G, 3]."""
    cur = goals[torch.arange(len(goals), device=goals.device), goal_index, :2]
    near = (cur - base_xy).norm(dim=-1) < radius
    index = torch.where(near, (goal_index + 1).clamp(max=num_goals - 1), goal_index)
    done = near & (goal_index == num_goals - 1)
    return index, done


def sample_velocity(n: int, ranges: dict[str, tuple[float, float]], generator: torch.Generator,
                    device) -> torch.Tensor:
    """[n, 3] (vx, vy, yaw rate) drawn uniformly from ``ranges`` (``CommandConfig.ranges``)."""
    lo = torch.tensor([ranges["lin_vel_x"][0], ranges["lin_vel_y"][0], ranges["yaw_rate"][0]], device=device)
    hi = torch.tensor([ranges["lin_vel_x"][1], ranges["lin_vel_y"][1], ranges["yaw_rate"][1]], device=device)
    return lo + (hi - lo) * torch.rand(n, 3, generator=generator, device=device)


def zero_small(command: torch.Tensor, threshold: float) -> torch.Tensor:
    """Commands [N, 3] whose norm is below ``threshold`` set to zero (a stand command)."""
    return torch.where((command.norm(dim=-1) < threshold)[:, None], torch.zeros_like(command), command)


def widen(level: float, tracking: torch.Tensor, cfg: CommandConfig) -> float:
    """Next curriculum level: one step up when the ending velocity episodes' mean tracking [n] is good enough."""
    if not cfg.curriculum or tracking.numel() == 0:
        return level
    return min(1.0, level + cfg.curriculum_step) if float(tracking.mean()) > cfg.curriculum_threshold else level
