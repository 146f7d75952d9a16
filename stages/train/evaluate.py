"""Fixed-protocol evaluation of a policy: does it walk, terrain type by terrain type.

rsl-rl's ``Train/mean_episode_length`` is a biased measure early in training (it averages only
the episodes that have ended), and the training env moves its curriculum as episodes end. So
the stage evaluates on envs of its own (``EvalEnvs``): curriculum off, no standing episodes,
no reference-state init, fixed seeds, every env on a fixed (type, row) cell, a straight
velocity command drawn once per episode from ``speed`` (forward, base frame). Each env's first
episode is followed for ``steps`` control steps (10 s), with the mean action (as deployed) or
sampled actions (as in training). "flat" is an extra cell on a flat grid of its own.

Per type (over its cells): ``survival`` (share of episodes with no fall within the rollout; leaving
the map is no fall), ``speed_ratio`` (mean base speed along the commanded direction / commanded
speed), ``yaw_rate_error`` (mean |w_z|, rad/s, the command being 0), ``tracking`` (mean
exp(-|v_cmd - v|^2 / std^2)) and ``distance`` (path length, m), each averaged over episodes, with
the per-step figures over the steps an episode survived.

Straight walks cannot show whether a policy turns on command, nor whether it stands when told to stop
(the harness's goal mode stops it at the last goal); the stage adds the turn probe (``turn_probe.py``:
held yaw commands on the flat grid) and its ``yaw_following``, and the stop probe (``stop_probe.py``:
walk, stop, stand) and its ``stop_survival``.
``python -m stages.train.evaluate_checkpoint CHECKPOINT`` runs it on any checkpoint of a run.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from shared import policy_obs as pobs
from shared.config import build, to_dict
from shared.evaluation import Protocol, grid_cells
from shared.evaluation.protocol_config import JUDGED_FALLS
from shared.sim import EnvConfig, ParkourEnv
from shared.sim.tiles import load_tiles

FLAT_TERRAIN = {"flat_rows": 1, "flat_cols": 1, "tile_size": 16.0, "flat_goal_distance": 8.0}
"""The "flat" evaluation cell's terrain: one flat 16 m tile of its own."""

TYPE_ALIAS = {"rough_ground": "rough", "climb_slope": "slope"}
"""Short names in the flat evaluation.json fields (``speed_ratio_rough``)."""


@dataclass
class TypeResult:
    """One terrain type's figures over its evaluated episodes."""

    episodes: int
    survival: float
    speed_ratio: float
    yaw_rate_error: float
    tracking: float
    distance: float
    episode_length_steps: float
    single_stance: float
    """Share of the alive steps with exactly one foot down: ~0.6-0.8 for a walk (each foot swings
    ~40% of a gait cycle), ~0 standing or lunging on both feet."""


@dataclass
class Evaluation:
    """One policy, one action mode, every evaluated type."""

    stochastic: bool
    steps: int
    types: dict[str, TypeResult] = field(default_factory=dict)
    turn: list[dict] = field(default_factory=list)
    """The turn probe's records (``turn_probe.probe``), each with its command's ``name``; empty when off."""
    stop: list[dict] = field(default_factory=list)
    """The stop probe's records (``stop_probe.probe``), one per schedule; empty when off."""

    def flat(self, suffix: str = "") -> dict[str, float]:
        """``<metric>_<type><suffix>`` fields (plus ``_all``), then ``heading_rate_<command><suffix>`` and
        ``yaw_following<suffix>`` when the turn probe ran and ``stop_survival_<schedule><suffix>`` when the
        stop probe did, for evaluation.json."""
        out = {}
        for name, r in self.types.items():
            key = TYPE_ALIAS.get(name, name)
            for metric, value in asdict(r).items():
                out[f"{metric}_{key}{suffix}"] = value
        for rec in self.turn:
            out[f"heading_rate_{rec['name']}{suffix}"] = rec["heading_rate"]
        if self.turn:
            out[f"yaw_following{suffix}"] = yaw_following(self.turn)
        for rec in self.stop:
            out[f"stop_survival_{rec['schedule']}{suffix}"] = stop_survival(rec)
        return out


def stop_survival(record: dict) -> float:
    """Share of a stop-probe schedule's envs alive at the stop that still stand at the end (nan if none)."""
    return record["alive_at_end"] / record["alive_at_stop"] if record["alive_at_stop"] else float("nan")


def yaw_following(records: list[dict]) -> float:
    """Mean heading rate / commanded yaw rate over the turn probe's records with a yaw command and a
    survivor: 1 follows, 0 ignores the command, < 0 turns the wrong way (nan if none)."""
    ratios = [r["heading_rate"] / r["command"][2] for r in records
              if r["command"][2] != 0 and not math.isnan(r["heading_rate"])]
    return sum(ratios) / len(ratios) if ratios else float("nan")


def eval_env_config(env: dict, num_envs: int, steps: int, speed: tuple[float, float], seed: int,
                    terrain: dict | None = None) -> EnvConfig:
    """The evaluation env: the training env's config with the protocol's overrides."""
    cfg = to_dict(env) if not isinstance(env, dict) else {**env}
    cfg = {k: (dict(v) if isinstance(v, dict) else v) for k, v in cfg.items()}
    cfg.update(num_envs=num_envs, seed=seed)
    cfg["curriculum"] = {**cfg.get("curriculum", {}), "enabled": False}
    straight = (0.0, 0.0)
    cfg["commands"] = {**cfg.get("commands", {}), "velocity_fraction": 1.0, "standing_fraction": 0.0,
                       "curriculum": False, "lin_vel_x_range": tuple(speed), "initial_lin_vel_x": tuple(speed),
                       "lin_vel_y_range": straight, "initial_lin_vel_y": straight, "yaw_rate_range": straight,
                       "initial_yaw_rate": straight, "resample_s": (1e6, 1e6), "stand_threshold": 0.0}
    cfg["reference_init"] = {**cfg.get("reference_init", {}), "probability": 0.0}
    cfg["terminations"] = {**cfg.get("terminations", {}), **JUDGED_FALLS, "episode_length_s": steps * 0.02 + 0.02}
    if terrain is not None:
        cfg["terrain"] = dict(terrain)
    return build(EnvConfig, cfg, "train.evaluation.env")


class EvalEnvs:
    """The evaluation envs of a training config: one on the training tiles, one on a flat grid."""

    def __init__(self, env_cfg: EnvConfig, tiles: Path | None, rows: tuple[int, ...], episodes: int, steps: int,
                 speed: tuple[float, float], seed: int, flat: bool = True):
        self.steps, self.seed = steps, seed
        self.parts: list[tuple[ParkourEnv, list[str]]] = []
        """(env, type name of each env)."""
        base = to_dict(env_cfg)
        if tiles is not None:
            table = load_tiles(tiles)
            # rows past the training selection (a low max_row) are left out, not an error
            grid = grid_cells(table, Protocol(rows=tuple(r for r in rows if r < table.num_rows) or (0,)))
            cells = [(c.type, c.col, c.row) for c in grid for _ in range(episodes)]
            if cells:
                env = ParkourEnv(eval_env_config(base, len(cells), steps, speed, seed))
                env.col[:] = torch.tensor([c for _, c, _ in cells])
                env.level[:] = torch.tensor([r for _, _, r in cells])
                self.parts.append((env, [n for n, _, _ in cells]))
        if flat:
            env = ParkourEnv(eval_env_config(base, episodes, steps, speed, seed + 1, FLAT_TERRAIN))
            self.parts.append((env, ["flat"] * episodes))

    @torch.inference_mode()
    def evaluate(self, policy: torch.nn.Module, stochastic: bool) -> Evaluation:
        """Roll ``policy`` out on every evaluation env from the same seeds and aggregate per type."""
        out = Evaluation(stochastic=stochastic, steps=self.steps)
        per_type: dict[str, list[dict[str, float]]] = {}
        for k, (env, names) in enumerate(self.parts):
            env.generator.manual_seed(self.seed + 7919 * k)
            # the sampled action draws from torch's global generator (rsl-rl's Normal): seed it too, in a
            # fork, so the sampled figures repeat and the training run's own random stream is left as it was
            dev = torch.device(env.device)
            with torch.random.fork_rng(devices=[dev] if dev.type != "cpu" else [], device_type=dev.type):
                torch.manual_seed(self.seed + 7919 * k + 1)
                for i, rec in enumerate(_rollout(env, policy, self.steps, stochastic)):
                    per_type.setdefault(names[i], []).append(rec)
        for name, recs in per_type.items():
            out.types[name] = _aggregate(recs)
        everything = [r for recs in per_type.values() for r in recs]
        if everything:
            out.types["all"] = _aggregate(everything)
        return out

    def close(self) -> None:
        """Finish the envs."""
        for env, _ in self.parts:
            env.close()


def _aggregate(recs: list[dict[str, float]]) -> TypeResult:
    """Mean of each figure over a type's episode records."""
    def mean(key: str) -> float:
        return sum(r[key] for r in recs) / len(recs)

    return TypeResult(episodes=len(recs), survival=mean("survived"), speed_ratio=mean("speed_ratio"),
                      yaw_rate_error=mean("yaw_rate_error"), tracking=mean("tracking"), distance=mean("distance"),
                      episode_length_steps=mean("steps"), single_stance=mean("single_stance"))


def _rollout(env: ParkourEnv, policy: torch.nn.Module, steps: int, stochastic: bool) -> list[dict[str, float]]:
    """Restart every env and follow its first episode for ``steps`` control steps; one record per env."""
    obs = env.reset()
    n, dev = env.num_envs, env.device
    running = torch.ones(n, dtype=torch.bool, device=dev)
    survived, along, yaw_err, track, path, single = (torch.zeros(n, device=dev) for _ in range(6))
    fell = torch.zeros(n, dtype=torch.bool, device=dev)
    cmd = obs["policy"].view(n, pobs.HISTORY, -1)[:, -1, pobs.SLICES["velocity_command"]].clone()  # 96 or 98 a frame
    cmd = cmd / pobs.SCALES["velocity_command"]
    speed = cmd[:, :2].norm(dim=-1).clamp(min=1e-6)
    prev_xy = env.backend.state("qpos")[:, :2].float().clone()
    for _ in range(steps):
        actions = policy(obs, stochastic_output=stochastic)
        obs, _, dones, extras = env.step(actions.to(dev))
        ended = running & dones.bool()
        fell |= ended & ~extras["time_outs"].bool()
        alive = running & ~ended  # this step's state is still the episode's (ended envs were reset)
        s = env.last_state
        v = s.base_lin_vel[:, :2]
        along += torch.where(alive, (v * cmd[:, :2]).sum(-1) / speed, torch.zeros_like(along))
        yaw_err += torch.where(alive, (s.base_ang_vel[:, 2] - cmd[:, 2]).abs(), torch.zeros_like(yaw_err))
        track += torch.where(running, extras["tracking_vel"], torch.zeros_like(track))
        single += (alive & (s.foot_contact.sum(-1) == 1)).float()
        xy = s.base_pos[:, :2]
        path += torch.where(alive, (xy - prev_xy).norm(dim=-1), torch.zeros_like(path))
        prev_xy = xy.clone()
        survived += running.float()
        running &= ~ended
        if not running.any():
            break
    env.reset()
    alive_steps = survived.clamp(min=1)
    return [{"survived": float(~fell[i]), "speed_ratio": float(along[i] / alive_steps[i] / speed[i]),
             "yaw_rate_error": float(yaw_err[i] / alive_steps[i]), "tracking": float(track[i] / alive_steps[i]),
             "distance": float(path[i]), "steps": float(survived[i]),
             "single_stance": float(single[i] / alive_steps[i])} for i in range(n)]
