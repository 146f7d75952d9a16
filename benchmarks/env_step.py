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

With ``--backend warp`` (the ``[gpu]`` extra) the same figures for MuJoCo-Warp, beside raw
``mujoco_warp.step`` (4 calls per control step on the same model and env count, captured as one CUDA
graph on a GPU, as the env's step is): 1024 and 4096 envs on a CUDA device, a small configuration (4
envs) on warp's CPU device; writes artifacts/bench/env_step_warp.json with ratio_proprio_vs_raw_<N>,
ratio_depth_vs_raw_<N> and ratio_depth_overhead_<N> (no numba breakdown: depth runs on the device).
Usage: python benchmarks/env_step.py [--envs 64 256 1024] [--steps 10] [--terrain artifacts/terrain_gen]
       python benchmarks/env_step.py --backend warp [--device cuda]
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


def rate(fn, n_envs: int, steps: int, sync=None) -> tuple[float, float]:
    """(control steps/s (env-steps summed over envs), cores busy: process CPU s per wall s) of ``steps`` calls of fn;
    ``sync`` waits for queued device work before the clock stops."""
    t, c = time.perf_counter(), time.process_time()
    for _ in range(steps):
        fn()
    if sync is not None:
        sync()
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


def raw_warp_step(backend, nstep: int):
    """``nstep`` raw mujoco_warp.step calls on the backend's model and data (one CUDA graph on a GPU)."""
    import mujoco_warp as mjw
    import warp as wp

    def physics():
        for _ in range(nstep):
            mjw.step(backend.m, backend.d)

    if backend.device.type != "cuda":
        return physics
    with wp.ScopedDevice(backend.wp_device):
        physics()  # load the kernels before the capture
        with wp.ScopedCapture(device=backend.wp_device) as capture:
            physics()
    return lambda: wp.capture_launch(capture.graph)


def warp_main(args) -> None:
    """The ``--backend warp`` run: env steps/s, proprio and with depth, vs raw mujoco_warp.step."""
    import warp as wp

    device = torch.device(args.device or ("cuda" if torch.cuda.is_available() else "cpu"))
    cuda = device.type == "cuda"
    sizes = args.envs or ([1024, 4096] if cuda else [4])
    steps, repeats = (args.steps, args.repeats) if cuda else (min(args.steps, 5), min(args.repeats, 3))
    sync = (lambda: (torch.cuda.synchronize(device), wp.synchronize_device(str(device)))) if cuda else None
    out: dict[str, float | str] = {"device": torch.cuda.get_device_name(device) if cuda else "cpu (warp CPU device)"}
    for n in sizes:
        envs = {mode: ParkourEnv(build(EnvConfig, {"num_envs": n, "backend": "warp", "device": str(device),
                                                   "nthread": args.nthread,
                                                   "depth": {"enabled": mode == "depth"}}))
                for mode in ("proprio", "depth")}
        actions = torch.zeros(n, envs["proprio"].num_actions, device=device)
        fns = {"raw": raw_warp_step(envs["proprio"].backend, envs["proprio"].decimation),
               "proprio": lambda e=envs["proprio"], a=actions: e.step(a),
               "depth": lambda e=envs["depth"], a=actions: e.step(a)}
        for f in fns.values():  # warm-up (and graph capture)
            f()
        rows = []
        for _ in range(repeats):
            row = {k: rate(f, n, steps, sync)[0] for k, f in fns.items()}
            row |= {"ratio_proprio": row["proprio"] / row["raw"], "ratio_depth": row["depth"] / row["raw"],
                    "overhead": row["proprio"] / row["depth"] - 1.0}
            rows.append(row)
        med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
        out |= {f"steps_per_s_proprio_{n}": round(med["proprio"], 1), f"steps_per_s_depth_{n}": round(med["depth"], 1),
                f"raw_steps_per_s_{n}": round(med["raw"], 1),
                f"ratio_proprio_vs_raw_{n}": round(med["ratio_proprio"], 3),
                f"ratio_depth_vs_raw_{n}": round(med["ratio_depth"], 3),
                f"ratio_depth_overhead_{n}": round(med["overhead"], 3), f"repeats_{n}": float(repeats)}
        out |= {f"buffer_{k}_{n}": float(v) for k, v in envs["depth"].backend.peaks().items()}
        print({k: v for k, v in out.items() if k.endswith(f"_{n}")}, flush=True)
    path = args.out if args.out is not None else ROOT / "artifacts/bench/env_step_warp.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    print(f"wrote {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, nargs="+", default=None, help="default 64 256 1024 (warp: 1024 4096 on CUDA)")
    ap.add_argument("--backend", choices=("cpu", "warp"), default="cpu")
    ap.add_argument("--device", default=None, help="warp backend's device (default: cuda when available, else cpu)")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--nthread", type=int, default=0)
    ap.add_argument("--terrain", type=Path, default=None, help="terrain_gen output folder (terrain.npz, tiles.parquet)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    if args.backend == "warp":
        warp_main(args)
        return
    args.envs = args.envs or [64, 256, 1024]
    args.out = args.out or ROOT / "artifacts/bench/env_step.json"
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
