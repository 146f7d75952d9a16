"""Control steps/s of the G1 parkour env at 64, 256 and 1024 envs, proprioception only and with
depth, each beside the raw batched physics rate (a plain mujoco.batch.Batch of the same model, env
count and threads, given the env's state, 4 physics steps per call) measured in the same run.

Writes artifacts/bench/env_step.json: steps_per_s_{proprio,depth}_<N>, raw_steps_per_s_<N>,
ratio_proprio_vs_raw_<N> (target >= 0.7 at 256), ratio_depth_overhead_<N> (extra time of the
depth step over the proprio step, target <= 0.25 at 256), the depth step's breakdown per control
step (depth_raycast_ms_<N>: the numba ray march incl. pose conversion, depth_processing_ms_<N>:
noise/blur/normalise/latency, depth_other_ms_<N>: the rest of the extra time, Python and copies),
raw_cores_busy_<N> (CPU seconds per second the raw batch got: below the thread count when other
processes hold the cores), on the env's default flat grid; with ``--terrain DIR`` (terrain_gen's
artifacts) the same figures on that terrain too, named ``..._terrain_<N>``. Each figure is the
median of interleaved repeats (the machine is shared: the three see the same load), and each
ratio is the median of the per-repeat ratios.
Usage: python benchmarks/env_step.py [--envs 64 256 1024] [--steps 10] [--terrain artifacts/terrain_gen]
"""

from __future__ import annotations

import argparse
import json
import statistics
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


def time_calls(obj, name: str, spent: dict[str, float]) -> None:
    """Add the wall time of every call of ``obj.name`` to ``spent[name]``."""
    fn = getattr(obj, name)

    def timed(*a, **k):
        t0 = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            spent[name] += time.perf_counter() - t0

    setattr(obj, name, timed)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, nargs="+", default=[64, 256, 1024])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=7)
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
        # the yardstick: a plain Batch (shared MjData, nothing bound), synced to the env's state each repeat
        raw = envs["proprio"].backend.raw_twin()
        fns = {"raw": lambda b=raw, k=envs["proprio"].decimation: b.step(nstep=k),
               "proprio": lambda e=envs["proprio"], a=actions: e.step(a),
               "depth": lambda e=envs["depth"], a=actions: e.step(a)}
        spent = {"cast": 0.0, "render": 0.0}
        for name in ("cast", "render"):
            time_calls(envs["depth"].depth_camera, name, spent)
        for f in fns.values():  # warm-up
            f()
        rows: list[dict[str, float]] = []
        # interleaved repeats: the three see the same machine load; medians, not the best
        for _ in range(args.repeats):
            row = {}
            envs["proprio"].backend.sync_twin(raw)
            for k, f in fns.items():
                spent.update(cast=0.0, render=0.0)
                row[k], row[f"cores_{k}"] = rate(f, n, args.steps)
                if k == "depth":
                    row["cast_ms"] = spent["cast"] / args.steps * 1e3
                    row["processing_ms"] = (spent["render"] - spent["cast"]) / args.steps * 1e3
            row["ratio_proprio"] = row["proprio"] / row["raw"]
            row["ratio_depth"] = row["proprio"] / row["depth"] - 1.0
            extra_ms = (n / row["depth"] - n / row["proprio"]) * 1e3
            row["other_ms"] = extra_ms - row["cast_ms"] - row["processing_ms"]
            rows.append(row)
        for e in envs.values():
            e.close()
        med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
        key = f"{suffix}_{n}"
        out[f"steps_per_s_proprio{key}"] = round(med["proprio"], 1)
        out[f"steps_per_s_depth{key}"] = round(med["depth"], 1)
        out[f"raw_steps_per_s{key}"] = round(med["raw"], 1)
        out[f"raw_cores_busy{key}"] = round(med["cores_raw"], 2)  # < nthread: other processes took the cores
        out[f"ratio_proprio_vs_raw{key}"] = round(med["ratio_proprio"], 3)
        out[f"ratio_depth_overhead{key}"] = round(med["ratio_depth"], 3)
        out[f"depth_raycast_ms{key}"] = round(med["cast_ms"], 3)
        out[f"depth_processing_ms{key}"] = round(med["processing_ms"], 3)
        out[f"depth_other_ms{key}"] = round(med["other_ms"], 3)
        out[f"repeats{key}"] = float(len(rows))
        print({k: v for k, v in out.items() if k.endswith(key)}, flush=True)
    out["num_threads"] = float(torch.get_num_threads())
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
