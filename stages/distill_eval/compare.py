"""Stage tables: the paper's Tables 1-3 over every train instance, and the training-dynamics figure.

Each train instance (``artifacts/train/<key>/``: its newest checkpoint and train_cfg.json) runs the
same protocol (cells, episodes, seeds) under one depth-noise setting. Writes ``artifacts/tables/``:

- ``eval.parquet``: one row per episode, ``model`` the instance key;
- ``tables.md`` / ``tables.csv`` / ``tables.tex``: Table 1 (success % per terrain type, the actors),
  Table 2 (target-near ratio, tracking velocity), Table 3 (ablations), each cell with its 95% interval
  and episode count, then survival and progress toward the goal per type for every instance; the LaTeX
  file holds one ``tabular`` per paper table in the paper's layout;
- ``training_dynamics.png``: tracking reward and losses over iterations, one line per instance.
"""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import torch

from shared.evaluation import episode_jobs, make_eval_env, parse_setting, rollout
from shared.evaluation.policies import TorchPolicy, load_checkpoint_actor, load_train_cfg
from shared.pipeline.context import StageContext
from stages.distill_eval import plots, tables
from stages.distill_eval.config import CompareConfig
from stages.distill_eval.stage import env_config, resolve_policy_file

TERRAIN = "artifacts/terrain_gen/terrain.npz"
TILES = "artifacts/terrain_gen/tiles.parquet"


def instances(ctx: StageContext) -> dict[str, Path]:
    """Train instance key -> its artifacts/train/<key>/ folder, from the stage's deps (matrix order)."""
    out: dict[str, Path] = {}
    for rel, path in ctx.deps.items():
        parts = Path(rel).parts
        if parts[:2] == ("artifacts", "train") and len(parts) == 4:
            out.setdefault(parts[2], path.parent)
    return out


def check_rows(cfg: CompareConfig, have: list[str]) -> None:
    """Every table row names a train instance the stage depends on."""
    for key in ("table1", "table3"):
        missing = [m for m in getattr(cfg, key) if m not in have]
        if missing:
            raise ValueError(f"tables.{key}: {missing} are not train instances (pipeline.yaml has {have})")


def evaluate_instance(name: str, folder: Path, cfg: CompareConfig, terrain: Path, tiles: Path) -> list[dict]:
    """Episode rows of one instance's newest checkpoint on the protocol, under ``cfg.noise``."""
    file = resolve_policy_file(folder / "checkpoints")
    train_cfg = load_train_cfg(folder / "train_cfg.json")
    setting = parse_setting(cfg.noise)
    run = make_eval_env(env_config(train_cfg, terrain, tiles), cfg.protocol, setting.overrides, cfg.nthread)
    actor = load_checkpoint_actor(file, train_cfg, run.env.get_observations(), run.env.num_actions).to(run.env.device)
    total = len(episode_jobs(run.cells, cfg.protocol.episodes))
    print(f"tables: {name} ({file.name}): {total} episodes of {len(run.cells)} cells", flush=True)
    recs = rollout(run.env, TorchPolicy(actor), run.cells, cfg.protocol.episodes, cfg.protocol.seed)
    run.env.close()
    return [{"model": name, "policy_file": f"{folder.name}/{file.name}", "noise": setting.name, **r} for r in recs]


def write_tables(table: pa.Table, cfg: CompareConfig, out: Path) -> str:
    """tables.md, tables.csv and tables.tex from the episode table; returns the markdown."""
    present = set(table["model"].to_pylist())
    types = [t for t in tables.TERRAIN_HEADERS if t in set(table["terrain_type"].to_pylist()) and t != "mean"]
    types += sorted(set(table["terrain_type"].to_pylist()) - set(types))
    cols, heads = [*types, "mean"], [tables.TERRAIN_HEADERS.get(t, t) for t in [*types, "mean"]]

    def labelled(records: list[dict]) -> list[dict]:
        return [{**r, "model": cfg.labels.get(r["model"], r["model"])} for r in records]

    t1 = labelled(tables.success_table(table, [m for m in cfg.table1 if m in present], cfg.noise, types))
    t2 = labelled(tables.metric_table(table, [m for m in cfg.table1 if m in present], cfg.noise))
    t3 = labelled(tables.success_table(table, [m for m in cfg.table3 if m in present], cfg.noise, types))
    m2 = ["target_near_ratio", "tracking_vel"]
    h2 = ["Target Near Ratio", "Tracking Vel"]
    # beside the paper's tables, every instance once: where success is 0 these say how far off it is
    every = [m for m in dict.fromkeys([*cfg.table1, *cfg.table3]) if m in present]
    t_surv = labelled(tables.survival_table(table, every, cfg.noise, types))
    t_prog = labelled(tables.progress_table(table, every, cfg.noise, types))
    t_walk = labelled(tables.speed_after_goal_table(table, every, cfg.noise, types))
    note = (f"Depth noise `{cfg.noise}`; {cfg.protocol.episodes} episode(s) per (terrain, row) cell, seed "
            f"{cfg.protocol.seed}, the same cells for every model. Cells: value [95% interval] (episodes); "
            "success intervals are Wilson score intervals, Table 2's mean +- 1.96 standard errors.\n")
    md = "\n".join([
        "# Tables 1-3 of the paper, reproduced\n", note,
        "## Table 1: performance comparison of different models across various terrains (success %)\n",
        tables.markdown(t1, cols, heads, first="Model/Terrain"),
        "\n## Table 2: quantitative comparison results\n", tables.markdown(t2, m2, h2, first="Model", digits=3),
        "\n## Table 3: ablation results under different configurations (success %)\n",
        tables.markdown(t3, cols, heads, first="Model/Terrain"),
        f"\n{tables.SURVIVAL_HEADING}\n", tables.markdown(t_surv, cols, heads, first="Model"),
        f"\n{tables.PROGRESS_HEADING}\n",
        tables.markdown(t_prog, cols, heads, first="Model", digits=2),
        f"\n{tables.SPEED_AFTER_GOAL_HEADING}\n",
        tables.markdown(t_walk, cols, heads, first="Model", digits=2),
    ]) + "\n"
    (out / "tables.md").write_text(md)
    tables.write_csv(out / "tables.csv", [("table1_success", t1, cols), ("table2", t2, m2),
                                          ("table3_ablation_success", t3, cols), ("survival", t_surv, cols),
                                          ("progress_m", t_prog, cols),
                                          ("speed_after_goal_m_per_s", t_walk, cols)])
    tex = ["% Tables 1-3 (pipeline run --to tables); cells: value [95% interval] (episodes)",
           "% Table 1: performance comparison of different models across various terrains",
           tables.latex(t1, cols, heads), "",
           "% Table 2: quantitative comparison results",
           tables.latex(t2, m2, h2, first="Model", digits=3, percent=False), "",
           "% Table 3: ablation results under different configurations",
           tables.latex(t3, cols, heads)]
    (out / "tables.tex").write_text("\n".join(tex) + "\n")
    return md


def run(cfg: CompareConfig, ctx: StageContext) -> None:
    torch.set_num_threads(1)
    terrain, tiles = ctx.dep(TERRAIN), ctx.dep(TILES)
    folders = instances(ctx)
    check_rows(cfg, list(folders))
    rows: list[dict] = []
    for name, folder in folders.items():
        rows += evaluate_instance(name, folder, cfg, terrain, tiles)
    table = pa.Table.from_pylist(rows)
    pq.write_table(table, ctx.out("eval.parquet"))
    print(write_tables(table, cfg, ctx.out_dir), flush=True)
    metrics = {name: pq.read_table(folder / "metrics.parquet") for name, folder in folders.items()}
    plots.training_dynamics(metrics, cfg.dynamics, ctx.out("training_dynamics.png"))
