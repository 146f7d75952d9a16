"""Stage distill: DAgger from the privileged height-scan teacher (train@teacher) into a depth student.

The student acts (sampled), the teacher labels every visited state, the executed action is the
teacher's with probability p (annealed to 0): stages/distill_eval/dagger.py on rsl-rl-lib's
``Distillation`` / ``DistillationRunner``. The env is the teacher's training env (its terrain tiles,
commands, rewards) with the student's depth camera switched on: the same ``DepthCamera`` and noise
models as training and the evaluation harness (one depth pipeline). Writes ``artifacts/distill/``:

- ``checkpoints/model_<it>.pt``: student, teacher, optimiser, iteration; ``actor_state_dict`` is the
  student, so the harness and deploy read it like a train checkpoint;
- ``policy.onnx``: the student through train's export path (shared/models/onnx_export.py, the same
  deploy metadata); ``train_cfg.json``: the student's class, obs groups and env config, as train's;
- ``distill_metrics.parquet``: per iteration the action loss, prediction loss, p, the executed teacher
  share and the teacher-student action gap per terrain type; ``distill_curves.png``.

Multi-GPU: under torchrun every rank distils (rsl-rl's NCCL setup, gradients all-reduced by
``Distillation.reduce_parameters``), rank 0 writes; see stages/distill_eval/distill_main.py.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import torch
from tensordict import TensorDict

from shared import policy_obs
from shared.config import build, to_dict
from shared.deploy_metadata import deploy_metadata
from shared.evaluation.policies import find_train_cfg, load_train_cfg
from shared.models import export_onnx
from shared.pipeline.context import StageContext
from shared.sim import ParkourEnv
from shared.sim.config import EnvConfig
from shared.sim.device import resolve_device
from stages.distill_eval.distill_config import DistillConfig
from stages.distill_eval.plots import distill_curves
from stages.distill_eval.stage import resolve_policy_file
from stages.distill_eval.student_runner import StudentRunner

TERRAIN = "artifacts/terrain_gen/terrain.npz"
TEACHER_TILES = "artifacts/train/teacher/train_tiles.parquet"

STUDENT_GROUPS = ["policy", "depth"]
"""The student's observation groups: the policy history and the depth image (paper Sec. 3.1)."""


def student_env_config(teacher_env: dict[str, Any], cfg: DistillConfig, terrain: Path, tiles: Path,
                       seed: int, device: str) -> dict[str, Any]:
    """The teacher's training env with the student's depth camera on and the distillation's size."""
    env = json.loads(json.dumps(teacher_env))  # a deep copy of plain data
    env.update(num_envs=cfg.num_envs, seed=seed, device=device, depth=to_dict(cfg.depth))
    env["terrain"] = {**env.get("terrain", {}), "heightfield": str(terrain), "tiles": str(tiles)}
    # Spawns at the tile start in the default pose: no reference motions are needed to distil.
    env.setdefault("reference_init", {})["probability"] = 0.0
    return env


def check_teacher_layout(teacher_cfg: dict[str, Any], obs: TensorDict, where: Path) -> list[str]:
    """The teacher's actor groups, each present in ``obs`` with the width it was trained on; else a
    ValueError naming the file and the group."""
    rl = teacher_cfg["rsl_rl"]
    groups = list(rl["obs_groups"]["actor"])
    scan = rl["actor"].get("scan_shape")
    for g in groups:
        if g not in obs.keys():
            raise ValueError(f"{where}: teacher observation group '{g}' is not among the distillation env's "
                             f"groups {sorted(obs.keys())}")
    if "depth" in groups:
        raise ValueError(f"{where}: teacher observation group 'depth': a teacher reads the privileged height scan "
                         "(train with model.perception: height_scan), not depth")
    for g in groups:
        width = obs[g].shape[-1]
        if g == "height_scan":
            if scan is None or width != int(scan[0]) * int(scan[1]):
                raise ValueError(f"{where}: teacher observation group 'height_scan' was trained on a "
                                 f"{scan} scan grid, the distillation env gives [N, {width}]")
    return groups


def rsl_rl_cfg(cfg: DistillConfig, teacher_actor: dict[str, Any], teacher_groups: list[str], rank: int = 0,
               gait_clock: bool = False) -> dict:
    """The ``train_cfg`` dict of rsl-rl's DistillationRunner (``teacher_actor``: the teacher run's rsl_rl actor;
    ``gait_clock``: the env observes the gait phase, so the student's frames carry it too)."""
    student = {"class_name": cfg.student.class_name, **cfg.student.actor_kwargs,
               "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": cfg.student.action_std,
                                    "std_type": "scalar"}}
    if gait_clock:
        student["frame_dim"] = policy_obs.obs_dim(gait_clock=True)
    return {
        "num_steps_per_env": cfg.num_steps_per_env,
        "save_interval": cfg.save_interval,
        "obs_groups": {"student": STUDENT_GROUPS, "teacher": teacher_groups},
        "algorithm": {"class_name": "stages.distill_eval.dagger:DAgger", "num_learning_epochs": cfg.num_learning_epochs,
                      "gradient_length": cfg.gradient_length, "learning_rate": cfg.learning_rate,
                      "max_grad_norm": cfg.max_grad_norm, "loss_type": cfg.loss,
                      "teacher_prob": to_dict(cfg.teacher_prob), "prediction_loss_coef": cfg.prediction_loss_coef,
                      "seed": cfg.seed + rank,
                      "learning_rate_schedule": [list(p) for p in cfg.learning_rate_schedule or ()]},
        "student": student,
        "teacher": dict(teacher_actor),
        "multi_gpu": None,
        "check_for_nan": True,
    }


def run(cfg: DistillConfig, ctx: StageContext) -> None:
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.torch_threads)
    rank = int(os.environ.get("RANK", "0"))
    device = str(resolve_device(cfg.device))
    if device.startswith("cuda"):
        torch.cuda.set_device(device)

    teacher_file = resolve_policy_file(_artifact(ctx, cfg.teacher))
    teacher_cfg_path = find_train_cfg(teacher_file)
    teacher_cfg = load_train_cfg(teacher_cfg_path)
    env_dict = student_env_config(teacher_cfg["stage"].get("env", {}), cfg, ctx.dep(TERRAIN), ctx.dep(TEACHER_TILES),
                                  cfg.seed + rank, device)
    env = ParkourEnv(build(EnvConfig, env_dict, "distill.env"))
    teacher_groups = check_teacher_layout(teacher_cfg, env.get_observations(), teacher_cfg_path)

    train_cfg = rsl_rl_cfg(cfg, dict(teacher_cfg["rsl_rl"]["actor"]), teacher_groups, rank, env.gait_clock)
    ckpt_dir = ctx.out("checkpoints/x").parent
    if rank == 0:
        train_cfg["logger"] = {"class_name": "stages.distill_eval.distill_metrics:DistillMetrics",
                               "metrics_path": str(ctx.out("distill_metrics.parquet")),
                               "total_iterations": cfg.iterations}
    runner = _runner(env, train_cfg, str(ckpt_dir) if rank == 0 else None, device, teacher_cfg_path)
    runner.alg.terrain_of = lambda: env.tiles.type_id[env.tile]
    runner.alg.terrain_names = tuple(env.tiles.type_names)
    if cfg.resume_from is not None:
        src = ctx.repo_root / cfg.resume_from
        if not src.is_file():
            raise FileNotFoundError(f"distill.resume_from: {cfg.resume_from} does not exist")
        runner.load(str(src))
        if not runner.alg.teacher_loaded or runner.current_learning_iteration == 0:
            raise ValueError(f"distill.resume_from: {cfg.resume_from} is not a student checkpoint "
                             "(no student_state_dict: a train checkpoint only gives the teacher)")
        print(f"distill: resumed from {cfg.resume_from} at iteration {runner.current_learning_iteration}", flush=True)
    else:
        runner.load(str(teacher_file))  # actor_state_dict -> the teacher
    if rank == 0:
        train_cfg["logger"]["first_iteration"] = runner.current_learning_iteration
        _write_student_cfg(ctx.out("train_cfg.json"), cfg, env_dict, train_cfg, teacher_file)
    print(f"distill: {cfg.num_envs} envs, teacher {teacher_file.name} ({teacher_cfg['rsl_rl']['actor']['class_name']}, "
          f"groups {teacher_groups}) -> student {cfg.student.class_name}, {cfg.iterations} iterations", flush=True)
    runner.learn(cfg.iterations, init_at_random_ep_len=cfg.resume_from is None)
    if rank != 0:
        env.close()
        return
    metrics = pq.read_table(ctx.out("distill_metrics.parquet"))
    distill_curves(metrics, ctx.out("distill_curves.png"), f"distill: {cfg.num_envs} envs")
    actor = teacher_cfg["stage"].get("model", {}).get("actor", "?")
    export_onnx(runner.alg.get_policy(), ctx.out("policy.onnx"),
                deploy_metadata(_student_name(cfg), cfg.depth, env) | {"teacher": f"{actor} (height scan)"})
    env.close()
    last = metrics.slice(metrics.num_rows - 1).to_pylist()[0]
    print("distill: last iteration " + "  ".join(f"{k} {v:.4f}" for k, v in last.items()
                                                 if k == "behavior" or k.startswith(("action_gap", "teacher_prob"))),
          flush=True)


def _runner(env: ParkourEnv, train_cfg: dict, log_dir: str | None, device: str, teacher_cfg: Path) -> StudentRunner:
    try:
        return StudentRunner(env, train_cfg, log_dir=log_dir, device=device)
    except ValueError as exc:  # PolicyModel's group checks name the group
        if "obs_groups['teacher']" in str(exc):
            raise ValueError(f"{teacher_cfg}: the teacher's observation layout does not fit the distillation env: "
                             f"{exc}") from None
        raise


ACTOR_NAMES = {"ParkourFormerActor": "parkourformer", "MLPActor": "mlp", "MoEActor": "moe",
               "TransformerActor": "transformer"}
"""Model class -> the actor name train's ONNX metadata uses (stages/train/config.py ACTORS)."""


def _student_name(cfg: DistillConfig) -> str:
    cls = cfg.student.class_name.rsplit(":", 1)[-1]
    return ACTOR_NAMES.get(cls, cls)


def _write_student_cfg(path: Path, cfg: DistillConfig, env_dict: dict, train_cfg: dict, teacher: Path) -> None:
    """train_cfg.json in train's layout ({"stage": {env, model}, "rsl_rl": {actor, obs_groups}}) for the
    harness and deploy, plus the distillation's own params."""
    env = {k: v for k, v in env_dict.items() if k not in ("device",)}
    doc = {"stage": {"env": env, "model": {"actor": "student"}, "distill": to_dict(cfg), "teacher": teacher.name},
           "rsl_rl": {"actor": train_cfg["student"], "obs_groups": {"actor": STUDENT_GROUPS}},
           "distillation": {k: v for k, v in train_cfg.items() if k not in ("logger",)}}
    path.write_text(json.dumps(doc, indent=1))


def _artifact(ctx: StageContext, rel: str) -> Path:
    """A declared dep (a folder or a file under one)."""
    if rel in ctx.deps:
        return ctx.dep(rel)
    for dep, p in ctx.deps.items():
        if rel.startswith(dep.rstrip("/") + "/"):
            return p / rel[len(dep.rstrip("/")) + 1:]
    return ctx.dep(rel)  # raises naming the deps
