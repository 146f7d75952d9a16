"""The per-step quantities every MDP term reads, computed once per control step for all envs."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class MdpState:
    """Batched robot state after a control step; every tensor is ``[N, ...]`` float32."""

    base_pos: torch.Tensor
    """[N, 3] pelvis position (world)."""
    base_quat: torch.Tensor
    """[N, 4] pelvis orientation (w, x, y, z)."""
    base_lin_vel: torch.Tensor
    """[N, 3] pelvis linear velocity in the base frame."""
    base_ang_vel: torch.Tensor
    """[N, 3] pelvis angular velocity in the base frame."""
    projected_gravity: torch.Tensor
    """[N, 3] unit gravity direction in the base frame."""
    joint_pos: torch.Tensor
    """[N, 29] joint positions (rad)."""
    joint_pos_rel: torch.Tensor
    """[N, 29] joint positions minus the default pose."""
    joint_pos_obs_rel: torch.Tensor
    """[N, 29] what the encoders report minus the default pose (true + calibration offset): the policy's view."""
    joint_vel: torch.Tensor
    """[N, 29] joint velocities (rad/s)."""
    joint_acc: torch.Tensor
    """[N, 29] joint accelerations (rad/s^2) of the last physics step."""
    torques: torch.Tensor
    """[N, 29] actuator torques (N m) of the last physics step."""
    action: torch.Tensor
    """[N, 29] this step's action."""
    last_action: torch.Tensor
    """[N, 29] the previous step's action."""
    command: torch.Tensor
    """[N, 3] velocity command (vx, vy, yaw rate) in the base frame."""
    foot_contact: torch.Tensor
    """[N, 2] bool: foot touching the ground."""
    foot_first_contact: torch.Tensor
    """[N, 2] bool: foot touched down this step."""
    foot_air_time: torch.Tensor
    """[N, 2] air time (s) the foot had when it touched down (0 elsewhere)."""
    foot_mode_time: torch.Tensor
    """[N, 2] how long (s) each foot has been in its current mode: in contact, or in the air."""
    heading_rate: torch.Tensor
    """[N] net heading change per second over the last ``rewards.heading_window_s`` of the episode (rad/s):
    the base yaw rate with the gait's in-cycle sway averaged out."""
    foot_vel_xy: torch.Tensor
    """[N, 2, 2] foot horizontal velocity (world)."""
    foot_height: torch.Tensor
    """[N, 2] height (m) of each foot's frame above the terrain under it."""
    gait_phase: torch.Tensor
    """[N] gait clock phase in [0, 1) (``env.gait``): episode time / period, mod 1."""
    contact_force: torch.Tensor
    """[N, B] contact force magnitude (N) on each body of the model."""
    terrain_height: torch.Tensor
    """[N] terrain height under the pelvis."""
    standing: torch.Tensor
    """[N] bool: a standing episode (zero command throughout)."""
    moving: torch.Tensor
    """[N] bool: the command's norm is above the stand threshold."""
    goal_heading_error: torch.Tensor
    """[N] bearing of the current goal from the base heading (rad, wrapped; 0 where no goal is steered to).
    This and the two below are filled only while a goal term has a weight (0 otherwise)."""
    goal_velocity: torch.Tensor
    """[N] base speed (m/s, world xy) along the unit vector to the current goal (0 where no goal is steered to)."""
    goal_speed: torch.Tensor
    """[N] forward speed limit (m/s) of a goal episode that is steering to a goal; 0 for velocity, standing
    and finished episodes (the goal terms' mask)."""
