"""One `cpu`-profile training iteration end to end (rsl-rl's loop over the real env and JointPPO),
broken down by where the time goes, beside raw batched physics of the same env count.

Inputs are built once in a temporary folder with the cpu profile's terrain_gen and
motion_retarget params; the train config is the cpu profile's, resolved from pipeline.yaml
(``-s`` style overrides with ``--set key=value``, e.g. ``--set env.num_envs=256``).

Parts (seconds per iteration, and ``share_<part>`` of the iteration):
collection: ``env_physics`` (the batched mujoco step), ``depth_raycast``, ``depth_processing``,
``env_mdp`` (the rest of env.step: state, rewards, terminations, resets, observations),
``policy_inference`` (alg.act), ``storage`` (alg.process_env_step), ``logging`` (rsl-rl's
bookkeeping and log), ``collect_other``; then ``style_reward_and_gae`` (alg.compute_returns);
update: ``update_actor_forward``, ``update_critic_forward``, ``update_prediction_loss``,
``update_discriminator_forward`` (its loss with the gradient penalty's first backward),
``update_generator_term``, ``update_policy_backward``, ``update_discriminator_backward``
(with the penalty's double backward), ``update_grad_clip``, ``update_optimizer_steps``,
``update_other``.

Headline figures: ``samples_per_s_end_to_end`` (num_envs x num_steps_per_env / iteration wall
time), ``raw_physics_steps_per_s`` (a plain mujoco.batch.Batch of the training env's model, env
count and threads, given the env's state, 4 physics steps per call, measured between iterations), and
``ratio_train_vs_raw_physics`` (target >= 0.15). Every figure is the median of interleaved
repeats (not the best: this machine is shared).

Writes artifacts/bench/train_iteration.json.
Usage: python benchmarks/train_iteration.py [--instance teacher] [--repeats 5] [--set env.num_envs=384 ...]
"""

from __future__ import annotations

import os

# As stages/train/__init__.py sets for the stage (it must precede torch's import): passive OpenMP
# workers, which sleep between torch ops instead of spinning on the cores MuJoCo's threads need.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402
from contextlib import contextmanager  # noqa: E402
from pathlib import Path  # noqa: E402

import torch  # noqa: E402
import yaml  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from shared.config import build, deep_merge, to_dict  # noqa: E402
from shared.pipeline.context import StageContext  # noqa: E402
from shared.pipeline.spec import load  # noqa: E402

PARTS = ("env_physics", "depth_raycast", "depth_processing", "env_mdp", "policy_inference", "storage", "logging",
         "collect_other", "style_reward_and_gae", "update_actor_forward", "update_critic_forward",
         "update_prediction_loss", "update_discriminator_forward", "update_generator_term",
         "update_policy_backward", "update_discriminator_backward", "update_grad_clip", "update_optimizer_steps",
         "update_other")


class Timers:
    """Seconds per named part, accumulated between ``reset`` calls."""

    def __init__(self) -> None:
        self.t: dict[str, float] = defaultdict(float)
        self.phase = "collect"
        """"collect" or "update": which loop a shared call (actor forward) is in."""

    @contextmanager
    def part(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.t[name] += time.perf_counter() - t0

    def wrap(self, obj, attr: str, name) -> None:
        """Time every call of ``obj.attr`` under ``name`` (a str, or a callable of the timers giving one)."""
        fn = getattr(obj, attr)

        def timed(*a, **k):
            with self.part(name(self) if callable(name) else name):
                return fn(*a, **k)

        setattr(obj, attr, timed)


def build_inputs(spec, profile: str, out: Path) -> tuple[Path, Path, Path]:
    """terrain.npz, tiles.parquet and motions.parquet of the profile's params, in ``out``."""
    from stages.motion_retarget.stage import run as retarget
    from stages.terrain_gen.stage import run as bake

    params = spec.resolve_params(profile)
    bake(params["terrain_gen"], StageContext.standalone("terrain_gen", out / "terrain_gen"))
    mr = params["motion_retarget"]
    mr.write_mcap, mr.write_plots = False, False
    retarget(mr, StageContext.standalone("motion_retarget", out / "motion_retarget"))
    return (out / "terrain_gen/terrain.npz", out / "terrain_gen/tiles.parquet",
            out / "motion_retarget/motions.parquet")


def parse_sets(items: list[str]) -> dict:
    """``a.b=v`` items -> nested dict (values parsed as YAML)."""
    out: dict = {}
    for item in items:
        key, _, value = item.partition("=")
        node = out
        *path, last = key.split(".")
        for p in path:
            node = node.setdefault(p, {})
        node[last] = yaml.safe_load(value)
    return out


def instrument(env, runner, timers: Timers) -> None:
    """Wrap the env, the algorithm and torch entry points with part timers."""
    from stages.train.algorithms import joint_ppo

    alg = runner.alg
    timers.wrap(env.backend, "step", "env_physics")
    if env.depth_camera is not None:
        cam = env.depth_camera
        timers.wrap(cam, "cast", "depth_raycast")
        timers.wrap(cam, "render", "_depth_render")
    timers.wrap(env, "step", "_env_step")
    timers.wrap(alg, "act", "policy_inference")
    timers.wrap(alg, "process_env_step", "storage")
    timers.wrap(runner.logger, "process_env_step", "logging")
    timers.wrap(runner.logger, "log", "logging")
    timers.wrap(alg, "compute_returns", "style_reward_and_gae")
    timers.wrap(alg.actor, "forward", lambda t: "update_actor_forward" if t.phase == "update" else "_act_forward")
    timers.wrap(alg.critic, "forward", lambda t: "update_critic_forward" if t.phase == "update" else "_critic_eval")
    timers.wrap(alg.discriminator, "loss", "update_discriminator_forward")
    timers.wrap(alg.discriminator, "generator_loss", "update_generator_term")
    timers.wrap(alg.optimizer, "step", "update_optimizer_steps")
    timers.wrap(alg.disc_optimizer, "step", "update_optimizer_steps")
    timers.wrap(joint_ppo, "prediction_loss", "update_prediction_loss")
    update = alg.update

    def timed_update():
        timers.phase = "update"
        backward = torch.Tensor.backward
        calls = [0]

        with_d = alg.amp_cfg.enabled

        def counted(self, *a, **k):  # per mini-batch: the policy loss first, then the discriminator's (AMP on)
            calls[0] += 1
            policy = not with_d or calls[0] % 2
            with timers.part("update_policy_backward" if policy else "update_discriminator_backward"):
                return backward(self, *a, **k)

        clip = torch.nn.utils.clip_grad_norm_

        def timed_clip(*a, **k):
            with timers.part("update_grad_clip"):
                return clip(*a, **k)

        torch.Tensor.backward, torch.nn.utils.clip_grad_norm_ = counted, timed_clip
        try:
            with timers.part("_update"):
                return update()
        finally:
            torch.Tensor.backward, torch.nn.utils.clip_grad_norm_ = backward, clip
            timers.phase = "collect"

    alg.update = timed_update


def split(t: dict[str, float], wall: float) -> dict[str, float]:
    """The named parts of one iteration from the raw timers (nested ones subtracted)."""
    depth = t.get("_depth_render", 0.0)
    out = {k: t.get(k, 0.0) for k in PARTS}
    out["depth_processing"] = max(0.0, depth - t.get("depth_raycast", 0.0))
    out["env_mdp"] = t.get("_env_step", 0.0) - t.get("env_physics", 0.0) - depth
    update_named = sum(out[k] for k in PARTS if k.startswith("update_") and k != "update_other")
    out["update_other"] = t.get("_update", 0.0) - update_named
    named = sum(v for k, v in out.items() if k != "collect_other")
    out["collect_other"] = max(0.0, wall - named)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--instance", default="parkourformer", help="train instance of pipeline.yaml's matrix, e.g. teacher")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--set", dest="sets", action="append", default=[], help="train config override key=value")
    ap.add_argument("--out", type=Path, default=ROOT / "artifacts/bench/train_iteration.json")
    args = ap.parse_args()

    from stages.train.config import TrainConfig
    from stages.train.runner import TrainRunner
    from stages.train.stage import build_env, select_tiles

    spec = load(ROOT / "pipeline.yaml")
    name = f"train@{args.instance}"
    base = to_dict(spec.resolve_params(args.profile, names=[name])[name])
    cfg = build(TrainConfig, deep_merge(base, parse_sets(args.sets)), "train")
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.torch_threads)
    with tempfile.TemporaryDirectory(prefix="train_iteration.") as tmp:
        tmp = Path(tmp)
        print("train_iteration: building the profile's terrain and motions ...", flush=True)
        terrain, tiles_src, motions = build_inputs(spec, args.profile, tmp)
        tiles = tmp / "train_tiles.parquet"
        select_tiles(tiles_src, tiles, cfg.terrain_types, cfg.max_row)
        env = build_env(cfg, terrain, tiles, seed=cfg.seed, device=cfg.device, motions=motions)
        runner = TrainRunner(env, cfg.rsl_rl_cfg(str(motions), cfg.device), log_dir=None, device=cfg.device)
        timers = Timers()
        instrument(env, runner, timers)
        raw_batch = env.backend.raw_twin()  # a plain Batch given the env's state: the raw-physics yardstick
        samples = cfg.env.num_envs * cfg.num_steps_per_env
        runner.learn(1, init_at_random_ep_len=True)  # warm-up: first calls, allocations
        rows: list[dict[str, float]] = []
        for r in range(args.repeats):
            timers.t.clear()
            t0 = time.perf_counter()
            runner.learn(1)
            wall = time.perf_counter() - t0
            parts = split(timers.t, wall)
            env.backend.sync_twin(raw_batch)
            t1 = time.perf_counter()
            for _ in range(cfg.num_steps_per_env):
                raw_batch.step(nstep=env.decimation)
            raw = samples / (time.perf_counter() - t1)
            rows.append({"iteration_s": wall, "raw_physics_steps_per_s": raw, **{f"{k}_s": v for k, v in parts.items()}})
            print(f"train_iteration: repeat {r + 1}/{args.repeats}: {wall:.2f} s, {samples / wall:.0f} samples/s, "
                  f"raw physics {raw:.0f} steps/s", flush=True)
    med = {k: statistics.median(row[k] for row in rows) for k in rows[0]}
    res = {"samples_per_iteration": float(samples), "num_envs": float(cfg.env.num_envs),
           "samples_per_s_end_to_end": samples / med["iteration_s"], **med}
    res["ratio_train_vs_raw_physics"] = res["samples_per_s_end_to_end"] / med["raw_physics_steps_per_s"]
    for k in PARTS:
        res[f"share_{k}"] = med[f"{k}_s"] / med["iteration_s"]
    res["collection_s"] = sum(med[f"{k}_s"] for k in PARTS[:8])
    res["update_s"] = sum(med[f"{k}_s"] for k in PARTS if k.startswith("update_"))
    res["torch_threads"] = float(torch.get_num_threads())
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1) + "\n")
    for k in sorted(PARTS, key=lambda k: -res[f"share_{k}"]):
        print(f"  {k:32s} {med[f'{k}_s']:7.3f} s  {res[f'share_{k}']:6.1%}")
    print(json.dumps({k: round(res[k], 3) for k in ("samples_per_s_end_to_end", "raw_physics_steps_per_s",
                                                     "ratio_train_vs_raw_physics", "iteration_s")}))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
