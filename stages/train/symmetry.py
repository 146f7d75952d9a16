"""Left-right mirror of the train env's observations and actions, for rsl-rl's symmetry extension.

The G1, its PD gains and its terrain are mirror-symmetric about the base's sagittal (x-z) plane, so a
policy that walks straight should be too: mirrored inputs give mirrored actions (Mittal et al., ICRA
2024; rsl-rl's ``Symmetry``). Without it PPO settles on one-sided gaits: policies here veered right at
~0.6 rad/s whatever their yaw command (stages/distill_eval/README.md). The mirror M maps

- joints: left <-> right, with roll and yaw joints negated (their axes lie in the plane; pitch axes are
  normal to it);
- vectors (base linear velocity, gravity): y negated; the angular velocity (a pseudo-vector): x and z
  negated; the command (vx, vy, yaw rate): vy and the yaw rate negated;
- the gait clock phase phi -> phi + 1/2 (the right foot's stance is the left's half a cycle later), so
  (sin, cos) are negated; the reference cycle is mirror-symmetric under the same shift (train README);
- the height scan: its y axis reversed (the grid is centred on the base); the depth image: its columns
  reversed. The D435 sits 1.75 cm left of the plane, so the depth mirror is approximate.

``augment`` has the signature rsl-rl's ``Symmetry`` calls (``env``, ``obs``, ``actions``) and returns
each input stacked with its mirror, [2B, ...], originals first.
"""

from __future__ import annotations

from functools import lru_cache

import torch
from tensordict import TensorDict

from shared import amp_state
from shared import policy_obs as pobs
from stages.train.joint_mirror import action_mirror, joint_mirror

_VECTOR = (1.0, -1.0, 1.0)
"""Sign of a mirrored vector's (x, y, z)."""
_PSEUDO = (-1.0, 1.0, -1.0)
"""Sign of a mirrored pseudo-vector's (x, y, z): an angular velocity."""
_COMMAND = (1.0, -1.0, -1.0)
"""Sign of a mirrored (vx, vy, yaw rate) command."""


def _frame_map(parts: list[tuple[str, int]]) -> tuple[list[int], list[float]]:
    """(source index, sign) of a frame laid out as ``parts`` (name, width)."""
    starts, at = {}, 0
    for name, width in parts:
        starts[name] = at
        at += width
    j_src, j_sign = joint_mirror()
    source, sign = [], []
    for name, width in parts:
        s0 = starts[name]
        if name in ("joint_pos", "joint_vel", "last_action"):
            source += [s0 + k for k in j_src]
            sign += j_sign
        elif width == 3 and name in ("base_lin_vel", "projected_gravity"):
            source += [s0, s0 + 1, s0 + 2]
            sign += list(_VECTOR)
        elif width == 3 and name == "base_ang_vel":
            source += [s0, s0 + 1, s0 + 2]
            sign += list(_PSEUDO)
        elif width == 3 and name == "velocity_command":
            source += [s0, s0 + 1, s0 + 2]
            sign += list(_COMMAND)
        elif name == "gait_phase":
            source += [s0, s0 + 1]
            sign += [-1.0, -1.0]
        else:
            raise ValueError(f"symmetry: no mirror for the observation term {name!r}")
    return source, sign


class Mirror:
    """M on the env's observation groups and on actions (index-and-sign maps, built once per layout)."""

    def __init__(self, gait_clock: bool, scan_shape: tuple[int, int], device: torch.device | str = "cpu",
                 driven: tuple[int, ...] | None = None):
        self.scan_shape = tuple(scan_shape)
        policy = list(pobs.layout(gait_clock))
        maps = {"policy": _frame_map(policy), "critic": _frame_map(policy + [("base_lin_vel", 3)]),
                "amp": _frame_map(list(amp_state.LAYOUT)), "action": action_mirror(driven)}
        self._maps = {k: (torch.tensor(src, device=device), torch.tensor(sgn, device=device)) for k, (src, sgn) in
                      maps.items()}
        self.frame_dims = {k: len(v[0]) for k, v in self._maps.items()}

    def _apply(self, key: str, x: torch.Tensor) -> torch.Tensor:
        """Mirror [B, F*D] (F frames of width D, or one) with the ``key`` map."""
        src, sgn = self._maps[key]
        d = len(src)
        shaped = x.reshape(len(x), -1, d)
        return (shaped[..., src.to(x.device)] * sgn.to(x.device, x.dtype)).reshape(x.shape)

    def actions(self, a: torch.Tensor) -> torch.Tensor:
        """[B, A] mirrored actions (residual joint targets of the driven joints, all 29 by default)."""
        return self._apply("action", a)

    def group(self, name: str, x: torch.Tensor) -> torch.Tensor:
        """One observation group mirrored, by its name in the train env."""
        if name in ("policy", "critic", "amp"):
            width = self.frame_dims[name]
            if x.shape[-1] % width:
                raise ValueError(f"symmetry: group {name!r} is {x.shape[-1]} wide, not a multiple of its "
                                 f"{width}-wide frame (gait clock setting differs?)")
            return self._apply(name, x)
        if name == "height_scan":
            nx, ny = self.scan_shape
            if x.shape[-1] != nx * ny:
                raise ValueError(f"symmetry: height_scan is {x.shape[-1]} wide, the grid {nx}x{ny} has {nx * ny}")
            return x.reshape(len(x), nx, ny).flip(-1).reshape(x.shape)
        if name == "depth":
            return x.flip(-1)  # [B, 1, H, W]: columns reversed
        raise ValueError(f"symmetry: no mirror for the observation group {name!r}")

    def observations(self, obs: TensorDict) -> TensorDict:
        """Every group of ``obs`` mirrored."""
        return TensorDict({k: self.group(k, v) for k, v in obs.items()}, batch_size=obs.batch_size,
                          device=obs.device)


@lru_cache(maxsize=8)
def _mirror(gait_clock: bool, scan_shape: tuple[int, int], driven: tuple[int, ...] | None) -> Mirror:
    return Mirror(gait_clock, scan_shape, driven=driven)


def mirror_for_env(env) -> Mirror:
    """The ``Mirror`` of a ``ParkourEnv`` (its gait clock, height-scan grid and driven joints)."""
    cfg = env.cfg
    driven = None if env.driven_ids is None else tuple(env.driven_ids.tolist())
    return _mirror(bool(cfg.gait.clock), tuple(cfg.observations.height_scan.grid_shape), driven)


def augment(env, obs: TensorDict | None = None, actions: torch.Tensor | None = None
            ) -> tuple[TensorDict | None, torch.Tensor | None]:
    """rsl-rl's data augmentation function: (obs; M obs) and (actions; M actions), each [2B, ...]."""
    m = mirror_for_env(env)
    obs_aug = None if obs is None else torch.cat([obs, m.observations(obs)], dim=0)
    act_aug = None if actions is None else torch.cat([actions, m.actions(actions)], dim=0)
    return obs_aug, act_aug
