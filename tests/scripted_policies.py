"""Scripted policies for the evaluation harness tests (no training needed).

- ``ZeroPolicy``: holds the default pose (pure PD); the G1 falls within about a second.
- ``ScriptedWalker``: legs held in the default stance, the body carried straight toward the current
  goal at ``speed`` by a force and torque on the waist (MuJoCo ``xfrc_applied``) that act only while
  a foot touches the ground, as a walker can only push off what is under its feet. Its "stride" is
  the foot's sole (the spheres span 0.17 m): a gap narrower than that always has a sphere on the
  ground; over a wider one the support is lost and the robot drops into the pit.
"""

from __future__ import annotations

import torch

from shared.g1 import FOOT_GEOMS
from shared.sim import ParkourEnv
from shared.sim.rotations import quat_rotate

GRAVITY = 9.81


class ZeroPolicy:
    """Zero actions [N, 29]."""

    def __call__(self, obs) -> torch.Tensor:
        return torch.zeros(obs["policy"].shape[0], 29)


class ScriptedWalker:
    """Carries the robot toward its goal while solid ground lies just under a foot; the actions are zeros.
    At the last goal it stops, or with ``walk_on`` it goes on at ``speed`` along world +x (a policy that
    ignores the stop command)."""

    def __init__(self, env: ParkourEnv, speed: float = 0.5, reach: float = 0.08, walk_on: bool = False):
        self.env, self.speed, self.reach, self.walk_on = env, speed, reach, walk_on
        self.xfrc = torch.from_numpy(env.backend.batch.bind("xfrc_applied"))  # [N, nbody, 6] world force, torque
        self.geom_xpos = torch.from_numpy(env.backend.batch.bind("geom_xpos"))  # [N, ngeom, 3]
        self.sole = torch.tensor([env.model.geom(g).id for side in FOOT_GEOMS for g in side])
        self.mass = float(env.model.body_subtreemass[env.pelvis_id])
        # MuJoCo counts xfrc_applied in cfrc_ext, which the env reads as contact: push on the waist-yaw
        # link (rigid to the pelvis but for the yaw hinge), not on the terminal pelvis or torso
        self.body = env.model.body("waist_yaw_link").id

    def __call__(self, obs) -> torch.Tensor:
        env, m = self.env, self.mass
        qpos = env.backend.state("qpos").float()
        qvel = env.backend.state("qvel").float()
        n = len(qpos)
        xy, z, quat = qpos[:, :2], qpos[:, 2], qpos[:, 3:7]
        vel = qvel[:, :3]
        omega = quat_rotate(quat, qvel[:, 3:6]) * torch.tensor([1.0, 1.0, 0.0])  # world frame, no yaw
        spheres = self.geom_xpos[:, self.sole].float()  # [N, 8, 3]
        ground = env.hmap.height_at(spheres[..., :2])  # [N, 8]
        gap = spheres[..., 2] - ground  # [N, 8] height of each sole sphere above the terrain under it
        supported = (gap < self.reach).any(-1).float()
        goal = env.tiles.goals[env.tile, env.goal_index, :2]
        to_goal = goal - xy
        dist = to_goal.norm(dim=-1, keepdim=True).clamp(min=1e-6)
        v_des = to_goal / dist * torch.clamp(dist * 2.0, max=self.speed)
        after = torch.tensor([self.speed if self.walk_on else 0.0, 0.0]).expand_as(v_des)
        v_des = torch.where(env.goal_reached[:, None], after, v_des)
        # hold the soles 4 cm above the highest ground under them
        z_ref = z - (gap.amin(-1) - 0.04)
        f = torch.zeros(n, 3)
        f[:, :2] = m * 4.0 * (v_des - vel[:, :2])
        f[:, 2] = m * (GRAVITY + 20.0 * (z_ref - z) - 6.0 * vel[:, 2])
        up = quat_rotate(quat, torch.tensor([0.0, 0.0, 1.0]).expand(n, 3))
        err = torch.cross(up, torch.tensor([0.0, 0.0, 1.0]).expand(n, 3), dim=-1)
        tau = 20.0 * err - 2.0 * omega  # the pelvis alone is light: stiffer gains ring at 50 Hz
        # pushing off needs ground under a foot; keeping upright does not (so a robot in a pit stays in it)
        wrench = torch.cat([f * supported[:, None], tau], -1)
        self.xfrc.zero_()
        self.xfrc[:, self.body] = wrench.to(self.xfrc.dtype)
        return torch.zeros(n, 29)
