"""Observation terms: the policy frame o_t, the critic frame, the AMP state s_t, the height
scan, and their histories. Layouts come from shared/policy_obs.py and shared/amp_state.py."""

from __future__ import annotations

import torch

from shared import amp_state as amp
from shared import policy_obs as pobs
from shared.sim.heightmap import HeightMap
from shared.sim.rotations import yaw_of
from shared.sim.state import MdpState


def policy_parts(s: MdpState) -> dict[str, torch.Tensor]:
    """Raw (unscaled, noise-free) parts of o_t by name, as in ``policy_obs.LAYOUT``."""
    return {"base_ang_vel": s.base_ang_vel, "projected_gravity": s.projected_gravity,
            "velocity_command": s.command, "joint_pos": s.joint_pos_obs_rel, "joint_vel": s.joint_vel,
            "last_action": s.action, "gait_phase": gait_phase_features(s.gait_phase)}


def gait_phase_features(phase: torch.Tensor) -> torch.Tensor:
    """[N, 2] (sin 2 pi phi, cos 2 pi phi) of the gait phase phi [N]."""
    angle = 2 * torch.pi * phase
    return torch.stack([torch.sin(angle), torch.cos(angle)], dim=-1)


def policy_frame(s: MdpState, noise_scale: float, generator: torch.Generator | None,
                 gait_clock: bool = False) -> torch.Tensor:
    """o_t [N, 96] ([N, 98] with the gait clock): parts in the paper's order, uniform noise (before
    scaling) then scales."""
    parts = policy_parts(s)
    out = []
    for name, width in pobs.layout(gait_clock):
        x = parts[name]
        if x.shape[-1] != width:
            raise ValueError(f"policy obs part {name}: expected width {width}, got {x.shape[-1]}")
        half = pobs.NOISE[name] * noise_scale
        if half > 0:
            x = x + (torch.rand(x.shape, generator=generator, device=x.device) * 2 - 1) * half
        out.append(x * pobs.SCALES[name])
    return torch.cat(out, dim=-1)


def critic_frame(s: MdpState, clean_frame: torch.Tensor | None = None, gait_clock: bool = False) -> torch.Tensor:
    """[N, 99] ([N, 101] with the gait clock): the noise-free o_t (``clean_frame`` if already computed)
    followed by the base linear velocity (privileged)."""
    clean = policy_frame(s, 0.0, None, gait_clock) if clean_frame is None else clean_frame
    return torch.cat([clean, s.base_lin_vel], dim=-1)


def amp_frame(s: MdpState) -> torch.Tensor:
    """s_t [N, 67] by ``shared.amp_state.amp_state`` (noise-free)."""
    return amp.amp_state(s.projected_gravity, s.joint_pos_rel, s.joint_vel, s.base_lin_vel, s.base_ang_vel)


def height_scan(s: MdpState, hmap: HeightMap, pattern: torch.Tensor, clip: float) -> torch.Tensor:
    """[N, K] terrain height minus base height at ``pattern`` [K, 2] points in the base yaw frame."""
    heights = hmap.scan(s.base_pos[:, :2], yaw_of(s.base_quat), pattern)
    return (heights - s.base_pos[:, 2:3]).clamp(-clip, clip)


class History:
    """Last ``length`` frames per env, oldest first, flattened to ``[N, length * D]``."""

    def __init__(self, num_envs: int, length: int, dim: int, device: torch.device | str):
        self.buf = torch.zeros(num_envs, length, dim, device=device)
        """[N, length, D] frames, oldest first."""

    def push(self, frame: torch.Tensor) -> None:
        """Append frame [N, D], dropping the oldest."""
        self.buf = torch.cat([self.buf[:, 1:], frame[:, None]], dim=1)

    def fill(self, ids: torch.Tensor, frame: torch.Tensor) -> None:
        """Set every slot of envs ``ids`` to ``frame`` [len(ids), D] (a fresh episode)."""
        if len(ids):
            self.buf[ids] = frame[:, None].expand(-1, self.buf.shape[1], -1)

    def flat(self) -> torch.Tensor:
        """[N, length * D]."""
        return self.buf.reshape(self.buf.shape[0], -1)
