"""Evaluation throughput of the per-terrain harness (shared/evaluation) beside the raw env step rate.

One run, same machine load: the harness rolls a freshly initialised MLP actor (deployment form, depth
on) through ``--episodes`` episodes per cell of the env's default flat grid (or ``--terrain DIR``),
timing episodes/s and env-steps/s (each env's step counted, as in env_step.py); then the same env's
plain ``step`` with zero actions and the raw batched physics (mujoco.batch.Batch.step, 4 physics steps).

Writes artifacts/bench/eval_throughput.json: eval_episodes_per_s, eval_env_steps_per_s,
env_steps_per_s, raw_steps_per_s, ratio_eval_vs_env_step, ratio_eval_vs_raw.
Usage: python benchmarks/eval_throughput.py [--envs 64] [--episodes 16] [--episode-s 2] [--terrain DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from shared.evaluation import Protocol, make_eval_env, parse_setting, rollout  # noqa: E402
from shared.evaluation.policies import TorchPolicy  # noqa: E402
from shared.models import MLPActor  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--episodes", type=int, default=16, help="episodes per cell (the flat grid has 4 cells)")
    ap.add_argument("--episode-s", type=float, default=2.0)
    ap.add_argument("--steps", type=int, default=50, help="steps of the plain env / raw physics timing")
    ap.add_argument("--nthread", type=int, default=0)
    ap.add_argument("--terrain", type=Path, default=None, help="terrain_gen output folder (terrain.npz, tiles.parquet)")
    ap.add_argument("--out", type=Path, default=ROOT / "artifacts/bench/eval_throughput.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    env_cfg: dict = {}
    if args.terrain is not None:
        env_cfg["terrain"] = {"heightfield": str(args.terrain / "terrain.npz"), "tiles": str(args.terrain / "tiles.parquet")}
    proto = Protocol(episodes=args.episodes, episode_length_s=args.episode_s, num_envs=args.envs)
    run = make_eval_env(env_cfg, proto, parse_setting("train").overrides, args.nthread)
    env = run.env
    torch.manual_seed(0)
    policy = TorchPolicy(MLPActor(env.get_observations(), {"actor": ["policy", "depth"]}, "actor", 29))

    calls = 0
    inner = policy

    def counting(obs):
        nonlocal calls
        calls += 1
        return inner(obs)

    t = time.perf_counter()
    recs = rollout(env, counting, run.cells, proto.episodes, proto.seed)
    wall = time.perf_counter() - t
    eval_steps = calls * env.num_envs

    zeros = torch.zeros(env.num_envs, 29)
    env.step(zeros)
    t = time.perf_counter()
    for _ in range(args.steps):
        env.step(zeros)
    env_rate = args.steps * env.num_envs / (time.perf_counter() - t)
    batch = env.backend.batch
    t = time.perf_counter()
    for _ in range(args.steps):
        batch.step(nstep=env.decimation)
    raw_rate = args.steps * env.num_envs / (time.perf_counter() - t)
    env.close()

    out = {"eval_episodes_per_s": round(len(recs) / wall, 2), "eval_env_steps_per_s": round(eval_steps / wall, 1),
           "env_steps_per_s": round(env_rate, 1), "raw_steps_per_s": round(raw_rate, 1),
           "ratio_eval_vs_env_step": round(eval_steps / wall / env_rate, 3),
           "ratio_eval_vs_raw": round(eval_steps / wall / raw_rate, 3),
           "episodes": float(len(recs)), "num_envs": float(env.num_envs), "episode_s": args.episode_s}
    print(out, flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
