"""Does a policy stop on command? Survival after a walking command drops to zero on a flat grid.

The harness's goal mode walks to the goal at the speed limit and then commands zero: the command,
and with it the reference gait's amplitude, drops to nothing in one control step. This probe walks
each env at ``speed`` in velocity mode (train's evaluation env otherwise: curriculum, noise and
reference init off, fixed seed, the training stand threshold), stops it at ``walk_s`` by one of
``SCHEDULES`` and counts the envs still standing ``stand_s`` later, with the mean action or sampled
ones. A policy that walks (``walk`` stands) but falls under ``abrupt`` fails the stop, not the walk. The train
stage runs it after its evaluation (``evaluation.stop_envs``): ``stop_survival_<schedule>`` in evaluation.json.

    python -m stages.train.stop_probe artifacts/train/teacher/checkpoints/model_950.pt
"""

from __future__ import annotations

import json
from pathlib import Path

import click
import torch

from shared.config import to_dict
from shared.g1.description import CONTROL_DT
from shared.sim import EnvConfig, ParkourEnv
from shared.sim.config import CommandConfig
from stages.train.evaluate import FLAT_TERRAIN, eval_env_config
from stages.train.turn_probe import hold_command, probe_actor

WALK_S, STAND_S = 4.0, 8.0
"""Default seconds of walking before the stop and of standing after it."""
SCHEDULES = ("walk", "abrupt", "ramp")
"""Forward command after ``walk_s``: held (the control), zero at once (the goal rule), or down linearly over
``ramp_s`` (zeroed below the stand threshold, as every command is)."""


def forward_command(schedule: str, t: float, speed: float, walk_s: float, ramp_s: float) -> float:
    """The forward command (m/s) of ``schedule`` at time ``t`` (s)."""
    if schedule not in SCHEDULES:
        raise ValueError(f"stop_probe: schedule {schedule!r} is not one of {SCHEDULES}")
    if schedule == "walk" or t < walk_s:
        return speed
    if schedule == "abrupt":
        return 0.0
    return speed * max(0.0, 1.0 - (t - walk_s) / ramp_s)


def probe(actor: torch.nn.Module, env_cfg: EnvConfig | dict, envs_per_schedule: int = 8, speed: float = 0.6,
          walk_s: float = WALK_S, stand_s: float = STAND_S, ramp_s: float = 1.0, seed: int = 5,
          stochastic: bool = False) -> list[dict]:
    """One record per schedule (``SCHEDULES`` order): its timing, the envs alive at ``walk_s`` and at the end,
    the median seconds from the stop to a fall among those that fell after it, and the mean distance (m)
    the standing ones moved from the stop (a policy that steps in place drifts a little)."""
    env_cfg = env_cfg if isinstance(env_cfg, dict) else to_dict(env_cfg)
    steps = max(1, round((walk_s + stand_s) / CONTROL_DT))
    stop_step = round(walk_s / CONTROL_DT)
    cfg = eval_env_config(env_cfg, len(SCHEDULES) * envs_per_schedule, steps, (speed, speed), seed, FLAT_TERRAIN)
    # the training stand threshold: a stop zeroes the reference gait as it does in training and in the harness
    cfg.commands.stand_threshold = env_cfg.get("commands", {}).get("stand_threshold", CommandConfig.stand_threshold)
    env = ParkourEnv(cfg)
    n = env.num_envs
    schedule = [s for s in SCHEDULES for _ in range(envs_per_schedule)]

    def command(t: float) -> torch.Tensor:
        vx = torch.tensor([forward_command(s, t, speed, walk_s, ramp_s) for s in schedule], device=env.device)
        return torch.stack([vx, torch.zeros_like(vx), torch.zeros_like(vx)], dim=-1)

    obs = hold_command(env, command(0.0))
    alive = torch.ones(n, dtype=torch.bool, device=env.device)
    fell_at = torch.full((n,), float("nan"))
    alive_at_stop = alive.clone()

    def base_xy() -> torch.Tensor:
        return env.backend.state("qpos")[:, :2].float().clone()

    stop_xy = base_xy()
    dev = torch.device(env.device)
    with torch.inference_mode(), torch.random.fork_rng(devices=[dev] if dev.type != "cpu" else [],
                                                       device_type=dev.type):
        torch.manual_seed(seed + 1)
        for k in range(steps):
            t = (k + 1) * CONTROL_DT
            # the env recomputes its command after the step from velocity_command: set the next one first
            env.velocity_command[:] = command(t)
            obs, _, dones, _ = env.step(actor(obs, stochastic_output=stochastic))
            fell = alive & dones.bool()
            fell_at[fell.cpu()] = t
            alive &= ~dones.bool()
            if k + 1 == stop_step:
                alive_at_stop = alive.clone()
                stop_xy = base_xy()
    drift = (base_xy() - stop_xy).norm(dim=-1).cpu()  # [N] m from the stop to the end
    env.close()
    out = []
    for i, name in enumerate(SCHEDULES):
        sl = slice(i * envs_per_schedule, (i + 1) * envs_per_schedule)
        standing = alive[sl].cpu()
        after = fell_at[sl][alive_at_stop[sl].cpu() & ~torch.isnan(fell_at[sl])] - walk_s
        out.append({"schedule": name, "envs": envs_per_schedule, "walk_s": walk_s, "stand_s": stand_s,
                    "alive_at_stop": int(alive_at_stop[sl].sum()),
                    "alive_at_end": int(alive[sl].sum()),
                    "median_fall_after_stop_s": float(after.median()) if len(after) else None,
                    "drift_m": float(drift[sl][standing].mean()) if standing.any() else None})
    return out


@click.command()
@click.argument("checkpoint", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--envs", default=8, show_default=True, help="Envs per schedule.")
@click.option("--speed", default=0.6, show_default=True, help="Walking command before the stop (m/s).")
@click.option("--walk-s", default=WALK_S, show_default=True, help="Seconds of walking before the stop.")
@click.option("--stand-s", default=STAND_S, show_default=True, help="Seconds the robot must stand after it.")
@click.option("--ramp-s", default=1.0, show_default=True, help="Length of the ramp schedule's slow-down (s).")
def main(checkpoint: Path, envs: int, speed: float, walk_s: float, stand_s: float, ramp_s: float) -> None:
    """Print, per schedule and action, the envs of a train checkpoint still standing after the stop."""
    actor, env_cfg = probe_actor(checkpoint)
    for mode, stochastic in (("mean", False), ("sampled", True)):
        for rec in probe(actor, env_cfg, envs, speed, walk_s, stand_s, ramp_s, stochastic=stochastic):
            print(json.dumps({"action": mode} | rec))


if __name__ == "__main__":
    main()
