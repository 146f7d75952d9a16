"""Train's evaluation protocol and turn probe on a policy: the stage's figures, and the same on any checkpoint.

``python -m stages.train.evaluate_checkpoint CHECKPOINT`` evaluates a checkpoint of a run without
resuming it: the run's own ``evaluation`` settings (from ``train_cfg.json``), its training tiles
(``train_tiles.parquet``), mean and sampled action and the turn and stop probes, i.e. the figures
``evaluation.json`` would hold had the run ended at that iteration.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import click
import torch

from shared.config import build, to_dict
from shared.evaluation.policies import find_train_cfg, load_checkpoint_actor, load_train_cfg
from shared.g1.description import CONTROL_DT
from shared.sim import EnvConfig
from stages.train import stop_probe, turn_probe
from stages.train.config import EvaluationConfig
from stages.train.evaluate import EvalEnvs, Evaluation, stop_survival, yaw_following


def nan_to_null(x):
    """NaN (a figure of no env, e.g. yaw_following when every probe env fell) -> None, so that
    evaluation.json is strict JSON (json.dumps would write a bare NaN that most readers refuse)."""
    if isinstance(x, dict):
        return {k: nan_to_null(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [nan_to_null(v) for v in x]
    return None if isinstance(x, float) and not math.isfinite(x) else x


def print_evaluation(e: Evaluation, when: str) -> None:
    """The stage's log lines of one evaluation: per type, then the turn and stop probes."""
    mode = "stochastic" if e.stochastic else "deterministic"
    for name, r in e.types.items():
        print(f"train: evaluation at {when} ({mode}) {name:20s} survival {r.survival:.0%}  speed ratio "
              f"{r.speed_ratio:.2f}  yaw-rate error {r.yaw_rate_error:.2f}  tracking {r.tracking:.3f}  "
              f"distance {r.distance:.1f} m  ({r.episodes} episodes)", flush=True)
    if e.turn:
        rates = "  ".join(f"{r['name']} {r['heading_rate']:+.2f}" for r in e.turn)
        print(f"train: turn probe at {when} ({mode}) heading rate (rad/s) {rates}  yaw following "
              f"{yaw_following(e.turn):.2f}", flush=True)
    if e.stop:
        alive = "  ".join(f"{r['schedule']} {stop_survival(r):.0%}" for r in e.stop)
        print(f"train: stop probe at {when} ({mode}) still standing {e.stop[0]['stand_s']:.1f} s after the stop: "
              f"{alive}", flush=True)


def evaluate_policy(policy: torch.nn.Module, evals: EvalEnvs, env_cfg: EnvConfig | dict, ev: EvaluationConfig,
                    when: str) -> dict[str, Evaluation]:
    """Every configured mode of ``ev`` (train's ``EvaluationConfig``) on ``evals``, with the probes; printed."""
    out = {}
    for mode in ev.modes:
        stochastic = mode == "stochastic"
        e = evals.evaluate(policy, stochastic=stochastic)
        if ev.turn_envs:
            recs = turn_probe.probe(policy, env_cfg, None, ev.turn_envs, ev.steps * CONTROL_DT, ev.seed, stochastic)
            e.turn = [{"name": n} | r for n, r in zip(turn_probe.COMMANDS, recs, strict=True)]
        if ev.stop_envs:
            seconds = ev.steps * CONTROL_DT  # walk 40% of the evaluation's length, then stand the rest
            e.stop = stop_probe.probe(policy, env_cfg, ev.stop_envs, walk_s=0.4 * seconds, stand_s=0.6 * seconds,
                                      seed=ev.seed, stochastic=stochastic)
        out[mode] = e
        print_evaluation(e, when)
    return out


@click.command()
@click.argument("checkpoint", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--terrain", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              default="artifacts/terrain_gen/terrain.npz", show_default=True, help="terrain_gen's heightfield.")
@click.option("--steps", type=int, default=None, help="Control steps per episode [the run's evaluation.steps, "
              "or 500 where the run had it off].")
@click.option("--json", "json_out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write the flat figures (evaluation.json's fields) here.")
def main(checkpoint: Path, terrain: Path, steps: int | None, json_out: Path | None) -> None:
    """Train's evaluation protocol on CHECKPOINT (train_cfg.json and train_tiles.parquet one folder up)."""
    cfg_path = find_train_cfg(checkpoint)
    train_cfg = load_train_cfg(cfg_path)
    ev = build(EvaluationConfig, train_cfg["stage"].get("evaluation", {}), f"{cfg_path}: stage.evaluation")
    if steps is not None or ev.steps == 0:
        ev = build(EvaluationConfig, to_dict(ev) | {"steps": steps or 500}, "--steps")
    tiles = cfg_path.parent / "train_tiles.parquet"
    if not tiles.is_file():
        raise click.ClickException(f"{tiles}: missing (the train stage writes it beside train_cfg.json)")
    env = dict(train_cfg["stage"]["env"])
    env["terrain"] = dict(env.get("terrain", {}), heightfield=str(terrain), tiles=str(tiles))
    env_cfg = build(EnvConfig, env, f"{cfg_path}: stage.env")
    evals = EvalEnvs(env_cfg, tiles, ev.rows, ev.episodes, ev.steps, ev.speed, ev.seed, ev.flat)
    first = evals.parts[0][0]
    actor = load_checkpoint_actor(checkpoint, train_cfg, first.get_observations(), first.num_actions).eval()
    out = evaluate_policy(actor, evals, env_cfg, ev, checkpoint.name)
    evals.close()
    if json_out is not None:
        flat: dict = {"checkpoint": str(checkpoint), "steps": ev.steps}
        for mode, e in out.items():
            flat |= e.flat("" if mode == "deterministic" else "_sampled")
        json_out.write_text(json.dumps(nan_to_null(flat), indent=1, allow_nan=False))


if __name__ == "__main__":
    main()
