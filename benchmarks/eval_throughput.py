"""Evaluation throughput of the per-terrain harness (shared/evaluation) beside the raw env step rate.

One run, same machine load: the harness rolls a freshly initialised MLP actor (deployment form, depth
on) through ``--episodes`` episodes per cell of the env's default flat grid (or ``--terrain DIR``),
streamed through ``--envs`` slots, timing episodes/s and env-steps/s (each env's step counted, as in
env_step.py); then the same episodes in waves of ``--envs`` (one ``rollout`` per wave: every slot steps
until the wave's last episode ends, as the harness did before session 32); then the same env's plain
``step`` with zero actions and the raw batched physics (mujoco.batch.Batch.step, 4 physics steps).

Writes artifacts/bench/eval_throughput.json: eval_episodes_per_s, eval_env_steps_per_s,
eval_waves_episodes_per_s, env_steps_per_s, raw_steps_per_s, ratio_stream_vs_waves,
ratio_eval_vs_env_step, ratio_eval_vs_raw.
Usage: python benchmarks/eval_throughput.py [--envs 16] [--episodes 16] [--episode-s 2] [--terrain DIR]
       [--rows 0 1 2] [--policy CKPT]   (a trained policy on the cpu terrain: --envs 108 --episodes 8 --episode-s 20)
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
    ap.add_argument("--envs", type=int, default=16, help="env slots (the flat grid's 4 cells x 16 episodes: 4 waves)")
    ap.add_argument("--episodes", type=int, default=16, help="episodes per cell (the flat grid has 4 cells)")
    ap.add_argument("--episode-s", type=float, default=2.0)
    ap.add_argument("--steps", type=int, default=50, help="steps of the plain env / raw physics timing")
    ap.add_argument("--nthread", type=int, default=0)
    ap.add_argument("--terrain", type=Path, default=None, help="terrain_gen output folder (terrain.npz, tiles.parquet)")
    ap.add_argument("--rows", type=int, nargs="*", default=[], help="difficulty rows (default: all)")
    ap.add_argument("--policy", type=Path, default=None,
                    help="a train checkpoint (.pt, train_cfg.json beside it or one folder up) instead of the fresh "
                         "MLP, in its own training env's config; needs --terrain")
    ap.add_argument("--out", type=Path, default=ROOT / "artifacts/bench/eval_throughput.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    env_cfg: dict = {}
    if args.terrain is not None:
        env_cfg["terrain"] = {"heightfield": str(args.terrain / "terrain.npz"), "tiles": str(args.terrain / "tiles.parquet")}
    train_cfg = None
    if args.policy is not None:
        if args.terrain is None:
            ap.error("--policy needs --terrain (the policy's training terrain)")
        from shared.evaluation.policies import find_train_cfg, load_checkpoint_actor, load_train_cfg
        from stages.distill_eval.stage import env_config

        train_cfg = load_train_cfg(find_train_cfg(args.policy))
        env_cfg = env_config(train_cfg, args.terrain / "terrain.npz", args.terrain / "tiles.parquet")
    proto = Protocol(episodes=args.episodes, episode_length_s=args.episode_s, num_envs=args.envs, rows=tuple(args.rows))
    run = make_eval_env(env_cfg, proto, parse_setting("train").overrides, args.nthread)
    env = run.env
    # a wave is num_envs // cells episodes of every cell: the waves must cover the same episodes as the stream
    per_wave = env.num_envs // len(run.cells)
    if per_wave < 1 or env.num_envs % len(run.cells) or args.episodes % per_wave:
        ap.error(f"--envs {env.num_envs} must be a multiple of the {len(run.cells)} cells whose episodes per cell "
                 f"divide --episodes {args.episodes} (one wave: the same episode count of every cell)")
    torch.manual_seed(0)
    if train_cfg is not None:
        policy = TorchPolicy(load_checkpoint_actor(args.policy, train_cfg, env.get_observations(), env.num_actions))
    else:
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

    # the same episodes in waves of num_envs: a wave's jobs are num_envs // cells episodes of every cell
    t = time.perf_counter()
    waves = [rollout(env, inner, run.cells, per_wave, proto.seed + w) for w in range(proto.episodes // per_wave)]
    wave_wall = time.perf_counter() - t
    wave_episodes = sum(len(w) for w in waves)

    zeros = torch.zeros(env.num_envs, env.num_actions)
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
           "eval_waves_episodes_per_s": round(wave_episodes / wave_wall, 2),
           "ratio_stream_vs_waves": round(len(recs) / wall / (wave_episodes / wave_wall), 3),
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
