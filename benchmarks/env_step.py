"""Control steps/s of the G1 parkour env at 64, 256 and 1024 envs, proprioception only and with
depth, each beside the raw batched physics rate (mujoco.batch.Batch.step of the same model and
env count, 4 physics steps per control step) measured in the same run.

Writes artifacts/bench/env_step.json: steps_per_s_{proprio,depth}_<N>, raw_steps_per_s_<N>,
ratio_proprio_vs_raw_<N> (target >= 0.6 at 256), ratio_depth_overhead_<N> (extra time of the
depth step over the proprio step, target <= 0.25 at 256), raw_cores_busy_<N> (CPU seconds per
second the raw batch got: below the thread count when other processes hold the cores), on the
env's default flat grid; with
``--terrain DIR`` (terrain_gen's artifacts) the same figures on that terrain too, named
``..._terrain_<N>``. Each figure is the best of a few interleaved repeats (the machine is shared;
the best run is the least disturbed one).
Usage: python benchmarks/env_step.py [--envs 64 256 1024] [--steps 10] [--terrain artifacts/terrain_gen]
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

from shared.config import build  # noqa: E402
from shared.sim import EnvConfig, ParkourEnv  # noqa: E402


def rate(fn, n_envs: int, steps: int) -> tuple[float, float]:
    """(control steps/s (env-steps summed over envs), cores busy: process CPU s per wall s) of ``steps`` calls of fn."""
    t, c = time.perf_counter(), time.process_time()
    for _ in range(steps):
        fn()
    wall = time.perf_counter() - t
    return n_envs * steps / wall, (time.process_time() - c) / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, nargs="+", default=[64, 256, 1024])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=4)
    ap.add_argument("--nthread", type=int, default=0)
    ap.add_argument("--terrain", type=Path, default=None, help="terrain_gen output folder (terrain.npz, tiles.parquet)")
    ap.add_argument("--out", type=Path, default=ROOT / "artifacts/bench/env_step.json")
    args = ap.parse_args()
    grounds = {"": {}}
    if args.terrain is not None:
        grounds["_terrain"] = {"heightfield": str(args.terrain / "terrain.npz"), "tiles": str(args.terrain / "tiles.parquet")}
    out: dict[str, float] = {}
    for (suffix, terrain), n in ((g, n) for g in grounds.items() for n in args.envs):
        envs = {mode: ParkourEnv(build(EnvConfig, {"num_envs": n, "nthread": args.nthread, "terrain": terrain,
                                                   "depth": {"enabled": mode == "depth"}}))
                for mode in ("proprio", "depth")}
        actions = torch.zeros(n, envs["proprio"].num_actions)
        batch = envs["proprio"].backend.batch
        fns = {"raw": lambda b=batch, k=envs["proprio"].decimation: b.step(nstep=k),
               "proprio": lambda e=envs["proprio"], a=actions: e.step(a),
               "depth": lambda e=envs["depth"], a=actions: e.step(a)}
        rates, cores = dict.fromkeys(fns, 0.0), dict.fromkeys(fns, 0.0)
        for f in fns.values():  # warm-up
            f()
        # interleaved repeats, best of each: the three see the same machine load
        for _ in range(args.repeats):
            for k, f in fns.items():
                r, c = rate(f, n, args.steps)
                if r > rates[k]:
                    rates[k], cores[k] = r, c
        for e in envs.values():
            e.close()
        key = f"{suffix}_{n}"
        out[f"steps_per_s_proprio{key}"] = round(rates["proprio"], 1)
        out[f"steps_per_s_depth{key}"] = round(rates["depth"], 1)
        out[f"raw_steps_per_s{key}"] = round(rates["raw"], 1)
        out[f"raw_cores_busy{key}"] = round(cores["raw"], 2)  # < nthread: other processes took the cores
        out[f"ratio_proprio_vs_raw{key}"] = round(rates["proprio"] / rates["raw"], 3)
        out[f"ratio_depth_overhead{key}"] = round(rates["proprio"] / rates["depth"] - 1.0, 3)
        print({k: v for k, v in out.items() if k.endswith(key)}, flush=True)
    out["num_threads"] = float(torch.get_num_threads())
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
