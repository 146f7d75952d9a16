"""Stage distill_eval (part 1): per-terrain evaluation of trained policies under a depth-noise sweep.

For every policy (a train checkpoint or its ONNX export) and noise setting, the protocol of
shared/evaluation runs N episodes per (terrain type, difficulty row) cell on its own env. Writes:

- ``eval.parquet``: one row per episode (model, checkpoint hash, cell, seed, noise, success, goals,
  target-near ratio, tracking velocity, distance, time to goal, termination cause, edge contacts,
  joint/torque-limit hits, the base path at 10 Hz);
- ``tables.md`` / ``tables.csv``: Tables 1-3 and the noise table, from eval.parquet alone;
- ``success_heatmap.png``, ``noise_sweep.png``, ``trajectories.png``;
- ``rollouts.mcap`` (Foxglove) and ``video/rollouts.mp4`` where an offscreen GL backend exists
  (else ``video/SKIPPED.txt`` says why).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import blake3
import pyarrow as pa
import pyarrow.parquet as pq
import torch

from shared.evaluation import Protocol, episode_jobs, make_eval_env, parse_setting, rollout
from shared.evaluation.policies import (
    OnnxPolicy,
    TorchPolicy,
    find_train_cfg,
    load_checkpoint_actor,
    load_train_cfg,
)
from shared.heightfield import Heightfield
from shared.pipeline.context import StageContext
from shared.sim import EnvConfig
from stages.distill_eval import plots, tables
from stages.distill_eval.config import DistillEvalConfig, PolicySpec
from stages.distill_eval.recording import record_rollouts, render_model, write_video

TERRAIN = "artifacts/terrain_gen/terrain.npz"
TILES = "artifacts/terrain_gen/tiles.parquet"


def resolve_policy_file(path: Path) -> Path:
    """A .pt/.onnx file as is; a folder -> its newest ``model_<it>.pt``; anything else raises naming it."""
    if path.is_dir():
        ckpts = sorted(path.glob("model_*.pt"), key=lambda p: int(re.sub(r"\D", "", p.stem) or -1))
        if not ckpts:
            raise FileNotFoundError(f"{path}: no model_<iteration>.pt checkpoint in the folder")
        return ckpts[-1]
    if not path.is_file():
        raise FileNotFoundError(f"{path}: policy file does not exist")
    if path.suffix not in (".pt", ".onnx"):
        raise ValueError(f"{path}: expected a .pt checkpoint or an .onnx export")
    return path


def env_config(train_cfg: dict[str, Any], terrain: Path, tiles: Path) -> dict[str, Any]:
    """The training env's config (from train_cfg.json) on the full terrain grid."""
    env = dict(train_cfg["stage"].get("env", {}))
    env["terrain"] = {**env.get("terrain", {}), "heightfield": str(terrain), "tiles": str(tiles)}
    return env


def evaluate_policy(spec: PolicySpec, file: Path, cfg: DistillEvalConfig, terrain: Path, tiles: Path,
                    ) -> tuple[str, list[dict], Any, dict]:
    """(model name, episode rows over every noise setting, a policy callable, the env config)."""
    train_cfg = load_train_cfg(find_train_cfg(file))
    name = spec.name or str(train_cfg["stage"].get("model", {}).get("actor", file.stem))
    digest = blake3.blake3(file.read_bytes()).hexdigest()[:16]
    env_cfg = env_config(train_cfg, terrain, tiles)
    # A privileged teacher reads the height scan (its env renders no depth, so the depth noise passes it by).
    perception = "height_scan" if "height_scan" in train_cfg["rsl_rl"]["obs_groups"]["actor"] else \
        "depth" if "depth" in train_cfg["rsl_rl"]["obs_groups"]["actor"] else "proprioception"
    rows: list[dict] = []
    policy = None
    # An env that renders no depth (the teacher's) is one the noise settings cannot reach: its episodes
    # under every setting are those of the first, so they are simulated once and labelled per setting.
    without_depth: tuple[str, list[dict]] | None = None
    for setting_name in cfg.noise:
        setting = parse_setting(setting_name)
        if without_depth is not None:
            print(f"distill_eval: {name}, noise {setting.name}: renders no depth, the episodes of noise "
                  f"{without_depth[0]}", flush=True)
            recs = without_depth[1]
        else:
            run = make_eval_env(env_cfg, cfg.protocol, setting.overrides, cfg.nthread)
            if policy is None:
                if file.suffix == ".onnx":
                    policy = OnnxPolicy(file)
                else:  # loaded on the CPU; the paper profile's env lives on the GPU
                    actor = load_checkpoint_actor(file, train_cfg, run.env.get_observations(), run.env.num_actions)
                    policy = TorchPolicy(actor.to(run.env.device))
            total = len(episode_jobs(run.cells, cfg.protocol.episodes))
            print(f"distill_eval: {name} ({file.name}), noise {setting.name}: {total} episodes of {len(run.cells)} "
                  f"cells on {run.env.num_envs} env slots", flush=True)
            recs = rollout(run.env, policy, run.cells, cfg.protocol.episodes, cfg.protocol.seed)
            if run.env.depth_camera is None:
                without_depth = (setting.name, recs)
            run.env.close()
        for r in recs:
            rows.append({"model": name, "ablation": spec.ablation, "perception": perception,
                         "friction_cone": env_cfg.get("friction_cone", EnvConfig.friction_cone), "policy_file": file.name,
                         "checkpoint_hash": digest,
                         "noise": setting.name, "corruption": setting.corruption, "strength": setting.strength, **r})
    return name, rows, policy, env_cfg


def write_tables(table: pa.Table, cfg: DistillEvalConfig, path_md: Path, path_csv: Path) -> str:
    """tables.md and tables.csv from eval.parquet's table; returns the markdown."""
    models = list(dict.fromkeys(table["model"].to_pylist()))
    ablation = {m: a for m, a in zip(table["model"].to_pylist(), table["ablation"].to_pylist(), strict=True)}
    types = list(dict.fromkeys(table["terrain_type"].to_pylist()))
    noise = cfg.table_noise
    main = [m for m in models if not ablation[m]]
    abl = [m for m in models if ablation[m]]
    t1 = tables.success_table(table, main, noise, types)
    t2 = tables.metric_table(table, models, noise)
    t3 = tables.success_table(table, abl, noise, types)
    parts = [f"# distill_eval tables\n\nDepth noise: `{noise}`. Cells: value [95% interval] (episodes); success "
             "intervals are Wilson score intervals, Table 2 intervals mean +- 1.96 standard errors.\n",
             "## Table 1: success rate (%) per terrain type\n", tables.markdown(t1, [*types, "mean"], [*types, "Mean"]),
             "\n## Table 2: target-near ratio and tracking velocity\n",
             tables.markdown(t2, ["target_near_ratio", "tracking_vel"], ["Target Near Ratio", "Tracking Vel"],
                             digits=3)]
    t_surv = tables.survival_table(table, models, noise, types)
    parts += [f"\n{tables.SURVIVAL_HEADING}\n",
              tables.markdown(t_surv, [*types, "mean"], [*types, "Mean"])]
    if "progress" in table.column_names:  # eval.parquet files written before the column lack it
        t_prog = tables.progress_table(table, models, noise, types)
        parts += [f"\n{tables.PROGRESS_HEADING}\n",
                  tables.markdown(t_prog, [*types, "mean"], [*types, "Mean"], digits=2)]
    if "speed_after_goal" in table.column_names:
        t_walk = tables.speed_after_goal_table(table, models, noise, types)
        parts += [f"\n{tables.SPEED_AFTER_GOAL_HEADING}\n",
                  tables.markdown(t_walk, [*types, "mean"], [*types, "Mean"], digits=2)]
    if "perception" in table.column_names:
        scan = sorted({m for m, p in zip(table["model"].to_pylist(), table["perception"].to_pylist(), strict=True)
                       if p == "height_scan"})
        if scan:
            parts.insert(1, f"Evaluated with the privileged height scan instead of depth: {', '.join(scan)} "
                            "(no depth noise reaches it: its noise-sweep rows are the same episodes).\n")
    if "friction_cone" in table.column_names:  # each policy runs on its training env's physics
        pyramid = sorted({m for m, c in zip(table["model"].to_pylist(), table["friction_cone"].to_pylist(),
                                            strict=True) if c == "pyramidal"})
        if pyramid:
            parts.insert(1, f"Simulated with MuJoCo's pyramidal friction cone, as trained: {', '.join(pyramid)}; "
                            "the other rows with the elliptic cone.\n")
    sections = [("table1_success", t1, [*types, "mean"]), ("table2", t2, ["target_near_ratio", "tracking_vel"]),
                ("survival", t_surv, [*types, "mean"])]
    if "progress" in table.column_names:
        sections.append(("progress_m", t_prog, [*types, "mean"]))
    if "speed_after_goal" in table.column_names:
        sections.append(("speed_after_goal_m_per_s", t_walk, [*types, "mean"]))
    if abl:
        parts += ["\n## Table 3: ablations, success rate (%)\n", tables.markdown(t3, [*types, "mean"], [*types, "Mean"])]
        sections.append(("table3_ablation_success", t3, [*types, "mean"]))
    for m in models:
        rt = tables.row_table(table, m, noise, types)
        parts += [f"\n## Success rate (%) per difficulty row (`{noise}`): {m}\n",
                  tables.markdown(rt, [*types, "mean"], [*types, "Mean"], first="Row")]
        sections.append((f"row_success:{m}", rt, [*types, "mean"]))
    for m in models:
        nt = tables.noise_table(table, m, list(cfg.noise), types)
        parts += [f"\n## Success rate (%) per depth-noise setting: {m}\n",
                  tables.markdown(nt, [*types, "mean"], [*types, "Mean"], first="Noise")]
        sections.append((f"noise_success:{m}", nt, [*types, "mean"]))
    md = "\n".join(parts) + "\n"
    path_md.write_text(md)
    tables.write_csv(path_csv, sections)
    return md


def run(cfg: DistillEvalConfig, ctx: StageContext) -> None:
    torch.set_num_threads(1)
    terrain, tiles = ctx.dep(TERRAIN), ctx.dep(TILES)
    rows: list[dict] = []
    first = None
    for spec, file in policy_rows(cfg, ctx):
        name, recs, policy, env_cfg = evaluate_policy(spec, file, cfg, terrain, tiles)
        if any(r["model"] == name for r in rows):
            raise ValueError(f"distill_eval.policies: two policies are named {name!r}; give each a name")
        rows += recs
        first = first or (name, policy, env_cfg)
    table = pa.Table.from_pylist(rows)
    pq.write_table(table, ctx.out("eval.parquet"))
    write_report(table, cfg, ctx.out_dir, Heightfield.load(terrain))
    name, policy, env_cfg = first
    if cfg.record_episodes:
        _record(cfg, env_cfg, policy, ctx)
    else:
        ctx.out("rollouts.mcap").write_bytes(b"")  # declared out; nothing was asked to be recorded
        ctx.out("video/SKIPPED.txt").write_text("record_episodes: 0\n")


def policy_rows(cfg: DistillEvalConfig, ctx: StageContext) -> list[tuple[PolicySpec, Path]]:
    """(row, policy file) of every row to evaluate; an optional row whose path is absent is skipped and logged."""
    out = []
    for spec in cfg.policies:
        path = _policy_path(spec, ctx)
        if path is None:
            producer = ctx.absent.get(spec.path)
            print(f"{spec.name or spec.path}: {spec.path} absent, row skipped"
                  + (f"; run `pipeline run --to {producer}` to add it" if producer else ""), flush=True)
            continue
        out.append((spec, resolve_policy_file(path)))
    if not out:
        raise FileNotFoundError("distill_eval.policies: every row is optional and absent: "
                                f"{', '.join(p.path for p in cfg.policies)}; nothing to evaluate")
    return out


def _policy_path(spec: PolicySpec, ctx: StageContext) -> Path | None:
    """A policy under artifacts/ must be a declared dep or optional dep (the engine hashes it); others are
    repo-relative. None: an optional row whose path is absent."""
    p = Path(spec.path)
    if p.parts[:1] == ("artifacts",):
        if spec.optional:
            return ctx.optional_dep(spec.path)
        if spec.path in ctx.absent:  # an optional dep of pipeline.yaml, read by a row that needs it
            raise FileNotFoundError(f"distill_eval.policies: {spec.path} is absent (an optional dep); build it with "
                                    f"`pipeline run --to {ctx.absent[spec.path] or '<its stage>'}` or mark the row "
                                    "optional: true")
        return ctx.dep(spec.path)
    p = p if p.is_absolute() else ctx.repo_root / p
    return None if spec.optional and not p.exists() else p


def write_report(table: pa.Table, cfg: DistillEvalConfig, out: Path, field: Heightfield) -> None:
    """Every table and picture, from the episode table alone."""
    md = write_tables(table, cfg, out / "tables.md", out / "tables.csv")
    print(md, flush=True)
    models = list(dict.fromkeys(table["model"].to_pylist()))
    types = list(dict.fromkeys(table["terrain_type"].to_pylist()))
    plots.success_heatmap(table, models[0], cfg.table_noise, types, out / "success_heatmap.png")
    plots.noise_sweep(table, models[0], types, out / "noise_sweep.png")
    plots.trajectories(table, field, models[0], cfg.table_noise, out / "trajectories.png")


def _record(cfg: DistillEvalConfig, env_cfg: dict, policy: Any, ctx: StageContext) -> None:
    """rollouts.mcap (and rollouts.mp4) of ``record_episodes`` episodes per terrain type, hardest row evaluated."""
    proto = Protocol(**{**vars(cfg.protocol), "episodes": 1, "type_episodes": {}, "episode_length_s": cfg.record_s})
    run = make_eval_env(env_cfg, proto, parse_setting(cfg.table_noise).overrides, cfg.nthread)
    by_type: dict[str, list] = {}
    for c in run.cells:
        by_type.setdefault(c.type, []).append(c)
    cells = [c for cs in by_type.values() for c in cs[-1:] * cfg.record_episodes]
    run.env.close()
    proto = Protocol(**{**vars(proto), "num_envs": len(cells)})
    run = make_eval_env(env_cfg, proto, parse_setting(cfg.table_noise).overrides, cfg.nthread)
    steps = int(round(cfg.record_s / run.env.dt))
    qpos = record_rollouts(run.env, policy, cells, steps, ctx.out("rollouts.mcap"))
    video = ctx.out("video/rollouts.mp4")
    if not cfg.video:
        (video.parent / "SKIPPED.txt").write_text("video: false in the stage params\n")
    elif not write_video(render_model(run.env.field, run.env.tiles.bounds[[c.tile for c in cells[:3]]].cpu().numpy()),
                         qpos[:, :3], video):
        (video.parent / "SKIPPED.txt").write_text("no offscreen GL backend (EGL or OSMesa) on this machine\n")
