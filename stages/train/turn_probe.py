"""Does a policy turn on command? Net heading rate under fixed (vx, vy, yaw rate) commands on a flat grid.

Train's evaluation commands straight walks only, where a policy that ignores its yaw command (or
veers one way whatever it is told) loses nothing; the harness's goal mode then fails on heading.
This probe holds each command for ``seconds`` in velocity mode (train's evaluation env otherwise:
curriculum, noise and reference init off, fixed seed) and reports, per command, the net heading change
per second (unwrapped yaw of the base, rad/s) and the net base speed (m/s: the distance from the
start, per second; a policy told to stand that walks on shows here) over the envs that did not fall, with
the mean action or sampled ones. ``yaw_following`` sums it up: the mean, over the commands with a yaw rate, of heading
rate / commanded rate (1 follows, 0 ignores the command, < 0 turns the wrong way). The train stage runs
it after its straight-walk evaluation (``evaluation.turn_envs``).

    python -m stages.train.turn_probe artifacts/train/teacher/checkpoints/model_950.pt
    python -m stages.train.turn_probe CKPT --command 0,0,0 --command 0.4,0,0 --command 0.8,0,0   # speed response
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import click
import torch

from shared import policy_obs as pobs
from shared.evaluation.policies import find_train_cfg, load_checkpoint_actor, load_train_cfg
from shared.g1.description import CONTROL_DT
from shared.sim import ParkourEnv
from shared.sim.rotations import yaw_of
from stages.train.evaluate import FLAT_TERRAIN, eval_env_config, yaw_following

COMMANDS: dict[str, tuple[float, float, float]] = {
    "straight": (0.5, 0.0, 0.0), "walk_left": (0.5, 0.0, 0.5), "walk_right": (0.5, 0.0, -0.5),
    "spin_left": (0.0, 0.0, 1.0), "spin_right": (0.0, 0.0, -1.0)}
"""(vx m/s, vy m/s, yaw rate rad/s) by name: straight, turning while walking either way, turning in place."""


def probe(actor: torch.nn.Module, env_cfg, commands=None, envs_per_command: int = 4, seconds: float = 10.0,
          seed: int = 5, stochastic: bool = False) -> list[dict]:
    """One record per command (default ``COMMANDS``, in order): the command, the mean net heading rate, the
    mean net speed and the envs alive."""
    commands = tuple(COMMANDS.values()) if commands is None else commands
    steps = max(1, round(seconds / CONTROL_DT))
    env = ParkourEnv(eval_env_config(env_cfg, len(commands) * envs_per_command, steps, (0.5, 0.5), seed, FLAT_TERRAIN))
    held = torch.tensor([c for c in commands for _ in range(envs_per_command)], dtype=torch.float32,
                        device=env.device)
    obs = hold_command(env, held)
    turned = torch.zeros(len(held), device=env.device)
    alive = torch.ones(len(held), dtype=torch.bool, device=env.device)
    prev = yaw_of(env.backend.state("qpos")[:, 3:7].float())
    start_xy = env.backend.state("qpos")[:, :2].float().clone()
    end_xy = start_xy.clone()  # [N, 2] base xy on each env's last step before a fall
    # sampled actions draw from torch's global generator: seed it in a fork (as train's EvalEnvs does)
    dev = torch.device(env.device)
    with torch.inference_mode(), torch.random.fork_rng(devices=[dev] if dev.type != "cpu" else [],
                                                       device_type=dev.type):
        torch.manual_seed(seed + 1)
        for _ in range(steps):
            obs, _, dones, _ = env.step(actor(obs, stochastic_output=stochastic))
            yaw = yaw_of(env.last_state.base_quat)
            step = (yaw - prev + math.pi) % (2 * math.pi) - math.pi
            turned += torch.where(alive, step, torch.zeros_like(step))
            alive &= ~dones.bool()
            end_xy = torch.where(alive[:, None], env.last_state.base_pos[:, :2], end_xy)
            prev = yaw.clone()
    env.close()
    out = []
    for i, c in enumerate(commands):
        sl = slice(i * envs_per_command, (i + 1) * envs_per_command)
        ok = alive[sl]
        rate = float((turned[sl][ok] / seconds).mean()) if ok.any() else float("nan")
        speed = float(((end_xy - start_xy)[sl][ok].norm(dim=-1) / seconds).mean()) if ok.any() else float("nan")
        out.append({"command": list(c), "heading_rate": rate, "speed": speed, "alive": int(ok.sum()),
                    "envs": envs_per_command})
    return out


def hold_command(env: ParkourEnv, command: torch.Tensor):
    """Put every env of a fresh ``env`` in velocity mode under ``command`` [N, 3]; the observations to act on."""
    env.velocity_mode[:] = True
    env.velocity_command[:] = command
    env.command[:] = command
    # the reset frames were built before the command was set: rewrite the history the env keeps, too
    env.policy_history.buf = with_command(env.policy_history.flat(), command).view_as(env.policy_history.buf)
    obs = env.get_observations()
    obs["policy"] = env.policy_history.flat()
    return obs


def probe_actor(checkpoint: Path) -> tuple[torch.nn.Module, dict]:
    """(actor in eval mode, the run's env config) of a train checkpoint (train_cfg.json one folder up)."""
    train_cfg = load_train_cfg(find_train_cfg(checkpoint))
    env_cfg = train_cfg["stage"]["env"]  # the probes replace its terrain by the flat grid
    probe_env = ParkourEnv(eval_env_config(env_cfg, 1, 1, (0.5, 0.5), 0, FLAT_TERRAIN))
    actor = load_checkpoint_actor(checkpoint, train_cfg, probe_env.get_observations(),
                                  probe_env.num_actions).eval()
    probe_env.close()
    return actor, env_cfg


def with_command(flat: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
    """The policy history [N, 8*F] with every frame's command slice replaced by ``command`` [N, 3]."""
    frames = flat.reshape(len(flat), pobs.HISTORY, -1).clone()
    frames[..., pobs.SLICES["velocity_command"]] = (command * pobs.SCALES["velocity_command"])[:, None]
    return frames.reshape(flat.shape)


@click.command()
@click.argument("checkpoint", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--envs", default=4, show_default=True, help="Envs per command.")
@click.option("--seconds", default=10.0, show_default=True, help="How long each command is held.")
@click.option("--command", "commands", multiple=True, metavar="VX,VY,WZ",
              help="Hold these commands (m/s, m/s, rad/s) instead of the named ones; repeatable.")
def main(checkpoint: Path, envs: int, seconds: float, commands: tuple[str, ...]) -> None:
    """Print the net heading rate and speed of a train checkpoint (train_cfg.json one folder up) per command."""
    held = tuple(parse_command(c) for c in commands) or None
    names = list(commands) if commands else list(COMMANDS)
    actor, env_cfg = probe_actor(checkpoint)
    for mode, stochastic in (("mean", False), ("sampled", True)):
        recs = probe(actor, env_cfg, held, envs_per_command=envs, seconds=seconds, stochastic=stochastic)
        for name, rec in zip(names, recs, strict=True):
            print(json.dumps({"action": mode, "name": name} | rec))
        print(json.dumps({"action": mode, "yaw_following": yaw_following(recs)}))


def parse_command(text: str) -> tuple[float, float, float]:
    """(vx, vy, yaw rate) from ``"vx,vy,wz"``; a click error naming the option otherwise."""
    try:
        vx, vy, wz = (float(x) for x in text.split(","))
    except ValueError:
        raise click.BadParameter(f"{text!r} is not three comma-separated numbers VX,VY,WZ",
                                 param_hint="--command") from None
    return vx, vy, wz


if __name__ == "__main__":
    main()
