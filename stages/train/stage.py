"""Stage train: ParkourFormer (or a baseline) with joint PPO + AMP + future prediction.

Reads terrain_gen's heightfield and tiles and motion_retarget's motions, runs
rsl-rl's on-policy loop over the batched MuJoCo env, and writes
``artifacts/train/<instance>/`` (one folder per instance of the train matrix in pipeline.yaml):

- ``checkpoints/model_<it>.pt``: actor, critic, optimisers, discriminator (tensors only);
- ``metrics.parquet``: one row per iteration with every loss, reward term,
  curriculum level and episode metric; ``tensorboard/``: the same as events;
- ``curves.png``; ``policy.onnx`` with the deploy metadata; ``train_cfg.json``;
- ``evaluation.json``: the fixed-protocol evaluation (``evaluate.py``, its own envs) of the policy
  before and after training, mean action and sampled, per terrain type: flat fields
  ``speed_ratio_flat``, ``survival_rough``, ... (mean action; ``..._sampled`` for samples), and
  the nested before/after results.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import torch

from shared.config import build, to_dict
from shared.deploy_metadata import deploy_metadata
from shared.models import export_onnx
from shared.pipeline.context import StageContext
from shared.sim import ParkourEnv
from shared.sim.config import EnvConfig
from shared.sim.device import resolve_device
from shared.sim.reference_init import ReferenceStates
from stages.train.assist import Support
from stages.train.config import TrainConfig
from stages.train.curves import plot_curves
from stages.train.evaluate import EvalEnvs, Evaluation
from stages.train.evaluate_checkpoint import evaluate_policy, nan_to_null
from stages.train.noise_cap import NoiseCap
from stages.train.phase import Phase
from stages.train.runner import TrainRunner
from stages.train.warm_start import warm_start

TERRAIN = "artifacts/terrain_gen/terrain.npz"
TILES = "artifacts/terrain_gen/tiles.parquet"
MOTIONS = "artifacts/motion_retarget/motions.parquet"


def select_tiles(src: Path, dst: Path, types: tuple[str, ...], max_row: int | None) -> int:
    """Write the tiles to train on (columns of ``types``, rows <= ``max_row``), renumbered densely."""
    table = pq.read_table(src)
    known = sorted(set(table["type"].to_pylist()))
    unknown = [t for t in types if t not in known]
    if unknown:
        raise ValueError(f"train.terrain_types: unknown type(s) {unknown} in {src.name} (have {known})")
    if types:
        table = table.filter(pc.is_in(table["type"], pa.array(list(types))))
    if max_row is not None:
        table = table.filter(pc.less_equal(table["row"], max_row))
    if table.num_rows == 0:
        raise ValueError(f"train.max_row: no tile of {src.name} is left (max_row={max_row}, types={list(types)})")
    cols = sorted(set(table["col"].to_pylist()))
    table = table.set_column(table.column_names.index("col"), "col",
                             pa.array([cols.index(c) for c in table["col"].to_pylist()], table.schema.field("col").type))
    pq.write_table(table, dst)
    return table.num_rows


def build_env(cfg: TrainConfig, terrain: Path, tiles: Path, seed: int, device: str,
              motions: Path | None = None) -> ParkourEnv:
    """The training env of ``cfg`` on terrain_gen's heightfield and the selected tiles (reference-state
    init from ``motions`` when the config asks for it)."""
    env_cfg = to_dict(cfg.env)
    env_cfg.update(seed=seed, device=device)
    env_cfg["terrain"].update(heightfield=str(terrain), tiles=str(tiles))
    if cfg.env.reference_init.probability > 0 and env_cfg["reference_init"]["motions"] is None:
        env_cfg["reference_init"]["motions"] = str(motions)
    if cfg.env.gait.reference_clip is not None and env_cfg["gait"]["motions"] is None:
        env_cfg["gait"]["motions"] = str(motions)
    return ParkourEnv(build(EnvConfig, env_cfg, "train.env"))


def build_warm_start_env(cfg: TrainConfig, seed: int, device: str) -> ParkourEnv:
    """The warm start's own replay env: the training env's observations, depth and randomisation on flat
    ground, ``warm_start.num_envs`` envs, no reference-state init (the replay sets every state)."""
    env_cfg = to_dict(cfg.env)
    env_cfg.update(seed=seed, device=device, num_envs=cfg.warm_start.num_envs)
    env_cfg["terrain"] = {}
    env_cfg["reference_init"] = {"probability": 0.0}
    return ParkourEnv(build(EnvConfig, env_cfg, "train.warm_start env"))


def run(cfg: TrainConfig, ctx: StageContext) -> None:
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.torch_threads)
    rank = int(os.environ.get("RANK", "0"))
    device = str(resolve_device(cfg.device))  # cuda:LOCAL_RANK per torchrun rank, for torch and warp alike
    if device.startswith("cuda"):
        torch.cuda.set_device(device)  # NCCL and bare .cuda() calls follow the rank's GPU

    tiles = ctx.out("train_tiles.parquet")
    n_tiles = select_tiles(ctx.dep(TILES), tiles, cfg.terrain_types, cfg.max_row)
    env = build_env(cfg, ctx.dep(TERRAIN), tiles, seed=cfg.seed + rank, device=device, motions=ctx.dep(MOTIONS))
    print(f"train: {cfg.env.num_envs} envs on {n_tiles} tiles, actor {cfg.model.actor}, "
          f"{cfg.iterations} iterations x {cfg.num_steps_per_env} steps", flush=True)

    train_cfg = cfg.rsl_rl_cfg(str(ctx.dep(MOTIONS)), device)
    ckpt_dir = ctx.out("checkpoints/x").parent
    resume_it, resume_infos = 0, {}
    if rank == 0:
        train_cfg["logger"] = {"class_name": "stages.train.metrics:MetricsWriter",
                               "metrics_path": str(ctx.out("metrics.parquet")),
                               "tensorboard_dir": str(ctx.out("tensorboard/x").parent),
                               "total_iterations": cfg.iterations}
        stage_cfg = to_dict(cfg)
        if env.gait_cycle is not None:  # consumers rebuild the same env without motions.parquet
            stage_cfg["env"]["gait"] |= {"cycle_offsets": env.gait_cycle.cpu().tolist(), "cycle_speed": env.gait_speed}
        if env.turn_cycle is not None:
            stage_cfg["env"]["gait"] |= {"turn_offsets": env.turn_cycle.cpu().tolist(), "turn_rate": env.turn_rate}
        ctx.out("train_cfg.json").write_text(json.dumps({"stage": stage_cfg, "rsl_rl": train_cfg}, indent=1))
    runner = TrainRunner(env, train_cfg, log_dir=str(ckpt_dir) if rank == 0 else None, device=device)
    if cfg.resume_from is not None:
        src = ctx.repo_root / cfg.resume_from
        if not src.is_file():
            raise FileNotFoundError(f"train.resume_from: {cfg.resume_from} does not exist")
        resume_infos = runner.load(str(src))
        resume_it = runner.current_learning_iteration
        print(f"train: resumed from {cfg.resume_from} at iteration {resume_it}", flush=True)
    if rank == 0:
        train_cfg["logger"]["first_iteration"] = resume_it
    if cfg.assist.enabled:  # the training env's alone: EvalEnvs and every later stage build envs without it
        env.support = Support(env, cfg.assist, cfg.num_steps_per_env, first_iteration=resume_it,
                              pace=float(resume_infos.get("support_pace", 1.0)))
    warm = {}
    if cfg.warm_start.enabled and resume_it == 0:
        ws_env = build_warm_start_env(cfg, seed=cfg.seed + rank, device=device)
        warm = warm_start(runner.alg.actor, ws_env, ReferenceStates(ctx.dep(MOTIONS), device), cfg.warm_start,
                          seed=cfg.seed + rank)
        ws_env.close()
        print("train: warm start " + ", ".join(f"{k} {v:.4g}" for k, v in warm.items()), flush=True)
    ev = cfg.evaluation
    # The training env's config (its terrain and tiles), with the protocol's overrides, in envs of its own.
    evals = EvalEnvs(env.cfg, tiles, ev.rows, ev.episodes, ev.steps, ev.speed, ev.seed, ev.flat) \
        if rank == 0 and ev.steps else None
    run_cfg = env.cfg  # the phase replaces env.cfg's rewards; the evaluations keep the run's config
    before = _evaluate(evals, runner, cfg, run_cfg, f"iteration {resume_it}")
    if cfg.phase.enabled:
        runner.alg.iteration_hooks.append(Phase(env, cfg.phase))
    if cfg.model.max_noise_std is not None or cfg.model.noise_std_schedule:
        runner.alg.iteration_hooks.append(NoiseCap(runner.alg.actor.distribution, cfg.model.max_noise_std,
                                                   cfg.model.noise_std_schedule))
    for hook in runner.alg.iteration_hooks:  # the first rollout's settings (a resume's included)
        hook(resume_it)
    runner.learn(cfg.iterations, init_at_random_ep_len=resume_it == 0)
    if rank != 0:
        env.close()
        return
    after = _evaluate(evals, runner, cfg, run_cfg, f"iteration {runner.current_learning_iteration}")
    env.close()
    if evals is not None:
        evals.close()
    # Written even when the evaluation is off: it is a declared out of the stage.
    report = _evaluation_report(before, after, resume_it, runner.current_learning_iteration, ev.steps) | warm
    ctx.out("evaluation.json").write_text(json.dumps(nan_to_null(report), indent=1, allow_nan=False))

    metrics = pq.read_table(ctx.out("metrics.parquet"))
    plot_curves(metrics, ctx.out("curves.png"), f"train: {cfg.model.actor}, {cfg.env.num_envs} envs")
    export_onnx(runner.alg.get_policy(), ctx.out("policy.onnx"), deploy_metadata(cfg.model.actor, cfg.env.depth, env))
    _summary(metrics)


def _evaluate(evals: EvalEnvs | None, runner: TrainRunner, cfg: TrainConfig, env_cfg: EnvConfig,
              when: str) -> dict[str, Evaluation]:
    """Run the fixed-protocol evaluation (and the turn and stop probes) in every configured mode and print it."""
    if evals is None:
        return {}
    return evaluate_policy(runner.alg.get_policy(), evals, env_cfg, cfg.evaluation, when)


def _evaluation_report(before: dict[str, Evaluation], after: dict[str, Evaluation], first: int, last: int,
                       steps: int) -> dict:
    """evaluation.json: flat after-training fields (mean action, and ``_sampled``), then before/after in full."""
    report: dict = {"first_iteration": first, "last_iteration": last, "steps": steps}
    for mode, a in after.items():
        report |= a.flat("" if mode == "deterministic" else "_sampled")
    for mode, a in after.items():
        report[mode] = {"before": {k: asdict(v) for k, v in before[mode].types.items()},
                        "after": {k: asdict(v) for k, v in a.types.items()}}
        if a.turn:
            report[mode]["turn"] = {"before": before[mode].turn, "after": a.turn}
        if a.stop:
            report[mode]["stop"] = {"before": before[mode].stop, "after": a.stop}
    return report


def _summary(metrics: pa.Table) -> None:
    """Print first/last values of the headline metrics to the log."""
    for col in ("Train/mean_episode_length", "Train/mean_reward", "metrics/tracking_vel", "Loss/prediction",
                "curriculum/mean_level"):
        if col in metrics.column_names:
            vals = [v for v in metrics[col].to_pylist() if v is not None]
            if vals:
                print(f"train: {col}: first {vals[0]:.4f}  last {vals[-1]:.4f}", flush=True)
