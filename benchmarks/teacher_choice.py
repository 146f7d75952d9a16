"""Which actor learns fastest per wall-clock second as the privileged height-scan teacher (train@teacher).

Each candidate actor trains with the cpu profile's train@teacher config (height scan, no depth
rendering) for the same wall-clock budget, on the profile's terrain and motions built once in a
temporary folder. The learning figure is rsl-rl's ``Train/mean_reward`` (mean env return of the last
100 finished episodes; the same env and reward for every actor), read after every iteration:

- ``<actor>_iteration_s`` (median), ``<actor>_iterations_count``;
- ``<actor>_mean_reward_first`` / ``_final`` (mean of the first / last 3 logged iterations);
- ``<actor>_reward_gain_per_hour``: (final - first) / wall seconds x 3600, the ranking figure;
- ``<actor>_curriculum_level_final``, ``<actor>_tracking_vel_final`` and ``<actor>_episode_length_final``
  (steps) where logged: the return is what PPO maximises, these say what it bought;
- ``best_actor_name``: the actor with the largest gain per hour.

Writes artifacts/bench/teacher_choice.json.
Usage: python benchmarks/teacher_choice.py [--budget-s 300] [--actors mlp moe transformer parkourformer]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as stages/train/__init__.py (before torch's import)

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import torch  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from train_iteration import build_inputs  # noqa: E402

from shared.config import build, deep_merge, to_dict  # noqa: E402
from shared.pipeline.spec import load  # noqa: E402

ACTORS = ("mlp", "moe", "transformer", "parkourformer")


def _mean(rows: list[dict], key: str) -> float | None:
    vals = [r[key] for r in rows if r.get(key) is not None]
    return statistics.fmean(vals) if vals else None


def train_for(actor: str, base: dict, budget_s: float, inputs: tuple[Path, Path, Path], tmp: Path) -> dict[str, float]:
    """Train ``actor`` as the teacher for ``budget_s`` wall-clock seconds; its figures."""
    from stages.train.config import TrainConfig
    from stages.train.runner import TrainRunner
    from stages.train.stage import build_env, select_tiles

    cfg = build(TrainConfig, deep_merge(base, {"model": {"actor": actor, "actor_kwargs": {}}}), "train")
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.torch_threads)
    terrain, tiles_src, motions = inputs
    tiles = tmp / f"{actor}_tiles.parquet"
    select_tiles(tiles_src, tiles, cfg.terrain_types, cfg.max_row)
    env = build_env(cfg, terrain, tiles, seed=cfg.seed, device=cfg.device, motions=motions)
    train_cfg = cfg.rsl_rl_cfg(str(motions), cfg.device)
    train_cfg["save_interval"] = 10**9
    train_cfg["logger"] = {"class_name": "stages.train.metrics:MetricsWriter",
                           "metrics_path": str(tmp / f"{actor}_metrics.parquet"),
                           "tensorboard_dir": str(tmp / f"{actor}_tb"), "total_iterations": 1}
    runner = TrainRunner(env, train_cfg, log_dir=str(tmp / f"{actor}_ckpt"), device=cfg.device)
    runner.logger.git_status_repos = []  # learn(1) per iteration: no repository snapshot each call
    rows, times = [], []
    t_start = time.perf_counter()
    while time.perf_counter() - t_start < budget_s:
        t0 = time.perf_counter()
        runner.learn(1, init_at_random_ep_len=not rows)  # rsl-rl's loop; the logger keeps its episode buffers
        times.append(time.perf_counter() - t0)
        rows.append(dict(runner.logger.writer.rows.get(runner.current_learning_iteration, {})))
        runner.current_learning_iteration += 1
    wall = time.perf_counter() - t_start
    env.close()
    first, final = _mean(rows[:3], "Train/mean_reward"), _mean(rows[-3:], "Train/mean_reward")
    out = {f"{actor}_iteration_s": statistics.median(times), f"{actor}_iterations_count": float(len(rows)),
           f"{actor}_wall_s": wall}
    if first is not None and final is not None:
        out |= {f"{actor}_mean_reward_first": first, f"{actor}_mean_reward_final": final,
                f"{actor}_reward_gain_per_hour": (final - first) / wall * 3600.0}
    for key, name in (("curriculum/mean_level", "curriculum_level_final"), ("metrics/tracking_vel", "tracking_vel_final"),
                      ("Train/mean_episode_length", "episode_length_final")):
        v = _mean(rows[-3:], key)
        if v is not None:
            out[f"{actor}_{name}"] = v
    print(f"teacher_choice: {actor}: {len(rows)} iterations in {wall:.0f} s, "
          + ", ".join(f"{k.removeprefix(actor + '_')} {v:.3f}" for k, v in out.items()), flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--budget-s", type=float, default=300.0, help="wall-clock training budget per actor")
    ap.add_argument("--actors", nargs="+", default=list(ACTORS), choices=ACTORS)
    ap.add_argument("--out", type=Path, default=ROOT / "artifacts/bench/teacher_choice.json")
    args = ap.parse_args()

    spec = load(ROOT / "pipeline.yaml")
    base = to_dict(spec.resolve_params(args.profile, names=["train@teacher"])["train@teacher"])
    res: dict[str, float | str] = {"budget_s": args.budget_s}
    with tempfile.TemporaryDirectory(prefix="teacher_choice.") as tmp:
        tmp = Path(tmp)
        print("teacher_choice: building the profile's terrain and motions ...", flush=True)
        inputs = build_inputs(spec, args.profile, tmp)
        for actor in args.actors:
            res |= train_for(actor, base, args.budget_s, inputs, tmp)
    gains = {a: res[f"{a}_reward_gain_per_hour"] for a in args.actors if f"{a}_reward_gain_per_hour" in res}
    if gains:
        res["best_actor_name"] = max(gains, key=gains.get)  # type: ignore[arg-type]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
