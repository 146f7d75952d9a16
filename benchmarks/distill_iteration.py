"""One `cpu`-profile DAgger iteration of the distill stage (rsl-rl's DistillationRunner over the real env
with depth on, the train@teacher actor labelling, the ParkourFormer student learning), for sizing the
profile's iterations.

The teacher is freshly initialised (its cost does not depend on its weights); the env is the
train@teacher env with the student's depth camera, as the stage builds it. Figures (medians of the
repeats): ``iteration_s``, ``collection_s`` (rollout: env steps with depth, student and teacher
forward), ``learn_s`` (the update), ``samples_per_s``.

Writes artifacts/bench/distill_iteration.json.
Usage: python benchmarks/distill_iteration.py [--repeats 3] [--profile cpu]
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

from shared.config import build, to_dict  # noqa: E402
from shared.pipeline.spec import load  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=ROOT / "artifacts/bench/distill_iteration.json")
    args = ap.parse_args()

    # the profile's terrain and motions, as train's benchmark builds them
    from train_iteration import build_inputs

    from shared.sim import ParkourEnv
    from shared.sim.config import EnvConfig
    from stages.distill_eval.distill import rsl_rl_cfg, student_env_config
    from stages.distill_eval.student_runner import StudentRunner
    from stages.train.stage import select_tiles

    spec = load(ROOT / "pipeline.yaml")
    params = spec.resolve_params(args.profile, names=["train@teacher", "distill"])
    teacher, cfg = params["train@teacher"], params["distill"]
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.torch_threads)
    teacher_rl = teacher.rsl_rl_cfg("unused", cfg.device)
    with tempfile.TemporaryDirectory(prefix="distill_iteration.") as tmp:
        tmp = Path(tmp)
        terrain, all_tiles, motions = build_inputs(spec, args.profile, tmp)
        tiles = tmp / "train_tiles.parquet"
        select_tiles(all_tiles, tiles, teacher.terrain_types, teacher.max_row)
        env_dict = student_env_config(to_dict(teacher.env), cfg, terrain, tiles, cfg.seed, cfg.device)
        # the stage reads a gait teacher's resolved cycle from its train_cfg.json; here it comes from the clips
        env_dict["gait"]["motions"] = str(motions)
        env = ParkourEnv(build(EnvConfig, env_dict, "distill.env"))
        runner = StudentRunner(env, rsl_rl_cfg(cfg, teacher_rl["actor"], teacher_rl["obs_groups"]["actor"],
                                               gait_clock=env.gait_clock), log_dir=None, device=cfg.device)
        runner.alg.teacher_loaded = True  # a fresh teacher: timing only
        collect, learn = [], []
        upd = runner.alg.update

        def timed_update():
            t0 = time.perf_counter()
            out = upd()
            learn.append(time.perf_counter() - t0)
            return out

        runner.alg.update = timed_update
        rows = []
        runner.learn(1, init_at_random_ep_len=True)  # warm-up
        learn.clear()
        for r in range(args.repeats):
            t0 = time.perf_counter()
            runner.learn(1)
            wall = time.perf_counter() - t0
            rows.append(wall)
            collect.append(wall - learn[-1])
            print(f"distill_iteration: repeat {r + 1}/{args.repeats}: {wall:.2f} s (update {learn[-1]:.2f} s)", flush=True)
        env.close()
    samples = cfg.num_envs * cfg.num_steps_per_env
    res = {"num_envs": float(cfg.num_envs), "samples_per_iteration": float(samples),
           "iteration_s": statistics.median(rows), "collection_s": statistics.median(collect),
           "learn_s": statistics.median(learn), "torch_threads": float(torch.get_num_threads())}
    res["samples_per_s"] = samples / res["iteration_s"]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
