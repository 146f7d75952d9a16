"""IK frames/s of the motion_retarget solver on one core, beside the cost of one Pinocchio FK +
Jacobian measured in the same run.

The workload is the real one: a procedural walking clip (1.0 m/s human, 50 Hz) scaled and
grounded exactly as the stage does, then solved frame by frame with warm starts (every
position and orientation task of the stage). The baseline is one
``computeJointJacobians`` call (forward kinematics plus the full Jacobian, what one IK
iteration needs from Pinocchio) on the same model.

Writes artifacts/bench/retarget.json: ik_frames_per_s (target >= 2000), ik_frame_us,
ik_iterations_mean, fk_jacobian_us, ratio_ik_frame_to_fk_jacobian (how many FK + Jacobian
costs one solved frame takes: the Python/numpy overhead over Pinocchio), plus
clip_frames and pipeline_frames_per_s (the whole retarget_clip of that clip, for context).
The same figures on real mocap (the CMU 131_02 walk fixture, cmu profile, 50 Hz) carry the
prefix ``cmu_``; ``ratio_cmu_vs_procedural_ik`` compares the two in the same run.
Each figure is the best of a few repeats (the machine is shared).
Usage: python benchmarks/retarget.py [--seconds 20] [--repeats 3]
"""

from __future__ import annotations

import os

# One core: single-threaded BLAS (set before numpy loads) and pinned to one CPU.
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from stages.motion_retarget import procedural  # noqa: E402
from stages.motion_retarget import retarget as rt  # noqa: E402
from stages.motion_retarget.bvh import parse_bvh  # noqa: E402
from stages.motion_retarget.config import RetargetConfig  # noqa: E402
from stages.motion_retarget.ik import KeypointIK  # noqa: E402
from stages.motion_retarget.skeletons import keypoints_from_bvh, load_profile  # noqa: E402


def capture_ik_problem(clip, cfg):
    """Run retarget_clip once, capturing the solver and its inputs (the stage's exact IK problem)."""
    captured = {}
    original = KeypointIK.solve

    def spy(self, tp, wp, tr, wr, q_init):
        captured.update(solver=self, args=(tp, wp, tr, wr, q_init))
        return original(self, tp, wp, tr, wr, q_init)

    KeypointIK.solve = spy
    try:
        t = time.perf_counter()
        out = rt.retarget_clip(clip, cfg)
        pipeline_s = time.perf_counter() - t
    finally:
        KeypointIK.solve = original
    return captured["solver"], captured["args"], out, pipeline_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="length of the walking clip (s)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=ROOT / "artifacts/bench/retarget.json")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

    import pinocchio as pin

    cfg = RetargetConfig()
    clip = procedural.walk_clip(1.0, args.seconds, cfg.procedural.fps)
    cmu = keypoints_from_bvh(parse_bvh(ROOT / "tests/fixtures/mocap/cmu_131_02.bvh"), load_profile("cmu"))
    problems = {"": capture_ik_problem(clip, cfg), "cmu_": capture_ik_problem(cmu, cfg)}
    timings = {k: [] for k in problems}
    for _ in range(args.repeats):   # interleaved, so both see the same machine load
        for k, (solver, (tp, wp, tr, wr, q_init), _, _) in problems.items():
            t = time.perf_counter()
            solver.solve(tp, wp, tr, wr, q_init)
            timings[k].append(time.perf_counter() - t)
    solver, (tp, wp, tr, wr, q_init), out, pipeline_s = problems[""]
    model, data = solver.model, solver.data
    q = out.q[out.num_frames // 2].copy()
    n = 20000
    fk_s = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        for _ in range(n):
            pin.computeJointJacobians(model, data, q)
        fk_s.append((time.perf_counter() - t) / n)

    fk = min(fk_s)
    res = {"fk_jacobian_us": fk * 1e6}
    for k, (solver, (tp, wp, tr, wr, q_init), _, pipeline_s) in problems.items():
        T = tp.shape[0]
        _, it, conv = solver.solve(tp, wp, tr, wr, q_init)
        ik_frame = min(timings[k]) / T
        res |= {f"{k}ik_frames_per_s": 1.0 / ik_frame, f"{k}ik_frame_us": ik_frame * 1e6,
                f"{k}ik_iterations_mean": float(np.mean(it)), f"{k}ik_converged_frac": float(np.mean(conv)),
                f"{k}clip_frames": float(T), f"{k}pipeline_frames_per_s": T / pipeline_s}
    res["ratio_ik_frame_to_fk_jacobian"] = res["ik_frame_us"] / res["fk_jacobian_us"]
    res["ratio_cmu_vs_procedural_ik"] = res["cmu_ik_frames_per_s"] / res["ik_frames_per_s"]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2) + "\n")
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
