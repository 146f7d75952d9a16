"""PPO + AMP + prediction update throughput: ParkourFormer vs the 1-MLP baseline on the same batch,
each also with the left-right mirror augmentation (``symmetry.augmentation``, stages/train/symmetry.py).

Both algorithms get the same rollout (observations, rewards, dones, amp_terminal drawn from one
seed, in the train env's observation shapes) and run JointPPO.update with the same settings
(FACTS §6: 5 epochs x 4 mini-batches). The rollout scoring (style reward) is timed with it,
since it is part of every iteration. Repeats alternate the two models and keep each one's best
time: on a shared 2-core host, contention only ever adds time.

Writes artifacts/bench/ppo_update.json:
    parkourformer_update_samples_per_s, mlp_update_samples_per_s   (rollout samples x epochs / s)
    ratio_parkourformer_vs_mlp_cost                                (ParkourFormer time / MLP time; target <= 3)
    {parkourformer,mlp}_symmetry_update_s, ratio_{parkourformer,mlp}_symmetry_vs_plain_cost
                                         (the mirrored mini-batches double the actor/critic passes, not D's)
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import types
from pathlib import Path

import numpy as np
import pyarrow as pa
import torch
from tensordict import TensorDict

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from shared import amp_state  # noqa: E402
from stages.train.algorithms import JointPPO, load_reference_motions  # noqa: E402

ACTORS = {
    "parkourformer": "shared.models.parkourformer:ParkourFormerActor",
    "mlp": "shared.models.baselines:MLPActor",
}
VARIANTS = {**{name: (name, False) for name in ACTORS}, **{f"{name}_symmetry": (name, True) for name in ACTORS}}
"""Timed variant -> (actor, mirror augmentation)."""


def periodic_motions(clips: int = 8, frames: int = 250, dt: float = 0.02) -> pa.Table:
    """Stand-in reference clips (smooth periodic joint motion) when motion_retarget has not run."""
    rng = np.random.default_rng(0)
    clip_ids, times, states = [], [], []
    for c in range(clips):
        t = np.arange(frames) * dt
        phase, amp = rng.uniform(0, 2 * np.pi, 29), rng.uniform(0.05, 0.5, 29)
        q = amp * np.sin(2 * np.pi * 1.5 * t[:, None] + phase)
        qd = amp * 2 * np.pi * 1.5 * np.cos(2 * np.pi * 1.5 * t[:, None] + phase)
        s = amp_state.amp_state(np.tile([0, 0, -1.0], (frames, 1)), q, qd, np.tile([0.6, 0, 0], (frames, 1)),
                                np.zeros((frames, 3)))
        clip_ids += [c] * frames
        times += list(t)
        states += s.astype(np.float32).tolist()
    return pa.table({"clip": clip_ids, "time": times,
                     "amp_state": pa.array(states, type=pa.list_(pa.float32(), amp_state.AMP_DIM))})


def make_obs(num_envs: int, g: torch.Generator) -> TensorDict:
    """One step of observations in the train env contract's shapes."""
    return TensorDict({
        "policy": torch.randn(num_envs, 8 * 96, generator=g),
        "depth": torch.rand(num_envs, 1, 18, 32, generator=g),
        "height_scan": torch.randn(num_envs, 187, generator=g),
        "amp": 0.3 * torch.randn(num_envs, 8 * 67, generator=g),
        "critic": torch.randn(num_envs, 99, generator=g),
    }, batch_size=[num_envs])


def build(actor: str, num_envs: int, steps: int, motions, symmetry: bool = False) -> JointPPO:
    """JointPPO exactly as rsl-rl's runner builds it from a train_cfg."""
    cfg = {
        "num_steps_per_env": steps,
        "obs_groups": {"actor": ["policy", "depth"], "critic": ["critic", "height_scan"], "amp": ["amp"]},
        "algorithm": {"class_name": "stages.train.algorithms.joint_ppo:JointPPO", "num_learning_epochs": 5,
                      "num_mini_batches": 4, "learning_rate": 1e-3, "entropy_coef": 0.01,
                      "amp_cfg": {"frame_dt": 0.02}},
        "actor": {"class_name": ACTORS[actor]},
        "critic": {"class_name": "rsl_rl.models:MLPModel", "hidden_dims": [512, 256, 128], "obs_normalization": True},
        "multi_gpu": None,
    }
    # what the mirror function reads of the env: no gait clock, the 17 x 11 height-scan grid
    env = types.SimpleNamespace(num_envs=num_envs, num_actions=29, driven_ids=None, cfg=types.SimpleNamespace(
        gait=types.SimpleNamespace(clock=False),
        observations=types.SimpleNamespace(height_scan=types.SimpleNamespace(grid_shape=(17, 11)))))
    if symmetry:
        cfg["algorithm"]["symmetry_cfg"] = {"use_data_augmentation": True,
                                            "data_augmentation_func": "stages.train.symmetry:augment"}
    obs = make_obs(num_envs, torch.Generator().manual_seed(0))
    # construct_algorithm takes the motions through the algorithm kwargs
    cfg["algorithm"]["reference_motions"] = motions
    return JointPPO.construct_algorithm(obs, env, cfg, "cpu")


def fill(alg: JointPPO, num_envs: int, steps: int, seed: int) -> None:
    """The same rollout for every model: env outputs depend on the seed only."""
    g = torch.Generator().manual_seed(seed)
    obs = make_obs(num_envs, g)
    with torch.inference_mode():
        for _ in range(steps):
            alg.act(obs)
            obs = make_obs(num_envs, g)
            extras = {"time_outs": torch.rand(num_envs, generator=g) < 0.01,
                      "amp_terminal": obs["amp"][:, -67:].clone()}
            alg.process_env_step(obs, torch.randn(num_envs, generator=g), torch.rand(num_envs, generator=g) < 0.02,
                                 extras)


def timed_update(alg: JointPPO, num_envs: int, steps: int, seed: int) -> float:
    """Seconds for style-reward scoring + GAE + the full update of one rollout."""
    fill(alg, num_envs, steps, seed)
    start = time.perf_counter()
    with torch.inference_mode():
        alg.compute_returns(make_obs(num_envs, torch.Generator().manual_seed(seed + 1)))
    losses = alg.update()
    elapsed = time.perf_counter() - start
    if not all(np.isfinite(v) for v in losses.values()):
        raise RuntimeError(f"non-finite losses: {losses}")
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=128)
    parser.add_argument("--steps", type=int, default=24)
    parser.add_argument("--repeats", type=int, default=4)
    parser.add_argument("--out", type=Path, default=ROOT / "artifacts" / "bench" / "ppo_update.json")
    args = parser.parse_args()

    motion_file = ROOT / "artifacts" / "motion_retarget" / "motions.parquet"
    source = motion_file if motion_file.is_file() else periodic_motions()
    print(f"reference motions: {motion_file if motion_file.is_file() else 'stand-in periodic clips'}")
    motions = load_reference_motions(source, window=10, frame_dt=0.02)

    torch.manual_seed(0)
    algs = {name: build(actor, args.envs, args.steps, motions, sym) for name, (actor, sym) in VARIANTS.items()}
    times: dict[str, list[float]] = {name: [] for name in VARIANTS}
    for alg in algs.values():  # warm-up (allocator, thread pool)
        timed_update(alg, args.envs, args.steps, seed=99)
    for rep in range(args.repeats):
        for name, alg in algs.items():
            times[name].append(timed_update(alg, args.envs, args.steps, seed=rep))
            print(f"{name:>14}: {times[name][-1]:.2f} s")

    samples = args.envs * args.steps * 5  # every rollout sample is used in each of the 5 epochs
    best = {name: min(t) for name, t in times.items()}
    result = {
        "rollout_samples": args.envs * args.steps,
        "learning_epochs": 5,
        "mini_batches": 4,
        "torch_threads": torch.get_num_threads(),
        "parkourformer_update_s": round(best["parkourformer"], 4),
        "mlp_update_s": round(best["mlp"], 4),
        "parkourformer_update_samples_per_s": round(samples / best["parkourformer"], 1),
        "mlp_update_samples_per_s": round(samples / best["mlp"], 1),
        "ratio_parkourformer_vs_mlp_cost": round(best["parkourformer"] / best["mlp"], 3),
    }
    for name in ACTORS:
        result[f"{name}_symmetry_update_s"] = round(best[f"{name}_symmetry"], 4)
        result[f"ratio_{name}_symmetry_vs_plain_cost"] = round(best[f"{name}_symmetry"] / best[name], 3)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
