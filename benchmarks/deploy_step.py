"""One full deploy policy step (observation + depth processing + ONNX + safety) vs the bare ONNX forward.

The policy is an untrained ParkourFormer actor (the default actor's graph: the cost is the
architecture's, not the weights'), exported by shared/models/onnx_export.py and bundled by the deploy
stage's writer; the step is ``Controller.policy_step`` of the robot runtime on one thread, fed a
LowState and a raw depth frame. The bare forward is ``session.run`` on the same inputs in the same
run, interleaved step by step so that contention on a shared host hits both alike.

Writes artifacts/bench/deploy_step.json:
    step_median_ms, step_p99_ms           one policy step (target: median <= 1 ms)
    forward_median_ms, forward_p99_ms     the bare onnxruntime forward
    lowcmd_median_ms                      building the 35-motor LowCmd with its CRC (every 2 ms tick)
    ratio_step_vs_forward                 step median / forward median
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402
from tensordict import TensorDict  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from shared import g1, policy_obs  # noqa: E402
from shared.config import build  # noqa: E402
from shared.models import ParkourFormerActor, export_onnx  # noqa: E402
from stages.deploy.bundle_writer import write_bundle  # noqa: E402
from stages.deploy.config import DeployConfig  # noqa: E402
from stages.deploy.runtime.bundle import load_bundle  # noqa: E402
from stages.deploy.runtime.controller import Controller  # noqa: E402
from stages.deploy.runtime.manifest import write_manifest  # noqa: E402
from stages.deploy.runtime.messages import NUM_MOTORS, IMUState_, LowState_, MotorState_  # noqa: E402
from stages.deploy.runtime.policy import OnnxPolicy  # noqa: E402
from stages.deploy.runtime.remote import encode_remote  # noqa: E402


def metadata() -> dict:
    """train's deploy metadata from shared.g1 (the fields the bundle writer requires)."""
    a = g1.ACTUATORS
    return {"joint_names": list(g1.JOINT_NAMES), "kp": a.kp.tolist(), "kd": a.kd.tolist(),
            "effort_limit": a.effort_limit.tolist(), "action_scale": a.action_scale.tolist(),
            "default_joint_pos": g1.DEFAULT_JOINT_POS.tolist(), "control_dt": g1.CONTROL_DT, "sim_dt": g1.SIM_DT,
            "policy_obs_layout": [list(x) for x in policy_obs.LAYOUT], "policy_obs_scales": policy_obs.SCALES,
            "history_frames": policy_obs.HISTORY, "actor": "parkourformer"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--out", type=Path, default=ROOT / "artifacts" / "bench" / "deploy_step.json")
    args = ap.parse_args()
    torch.manual_seed(0)
    torch.set_num_threads(1)
    obs = TensorDict({"policy": torch.randn(64, 8 * 96), "depth": torch.rand(64, 1, 18, 32)}, batch_size=[64])
    actor = ParkourFormerActor(obs, {"actor": ["policy", "depth"]}, "actor", 29).eval()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        export_onnx(actor, tmp / "src.onnx", metadata())
        out = tmp / "bundle"
        out.mkdir()
        write_bundle(out, tmp / "src.onnx", None, build(DeployConfig, {}, "deploy"), {"git_commit": "bench"})
        write_manifest(out)
        bundle = load_bundle(out)
        policy = OnnxPolicy(bundle, threads=1)
        ctrl = Controller(bundle, policy)
        rng = np.random.default_rng(0)
        q = g1.DEFAULT_JOINT_POS + rng.uniform(-0.05, 0.05, 29)
        motors = [MotorState_(q=float(q[i]), dq=0.1) for i in range(29)] + [MotorState_() for _ in range(NUM_MOTORS - 29)]
        state = LowState_(mode_machine=5, imu_state=IMUState_(quaternion=[0.999, 0.02, 0.03, 0.0], gyroscope=[0.1, 0, 0]),
                          motor_state=motors, wireless_remote=encode_remote())
        ctrl.on_lowstate(state, 0.0)
        yy, xx = np.mgrid[0:36, 0:64]
        ctrl.raw_depth = (1.0 + 0.03 * yy + 0.2 * np.sin(xx / 4.0)).astype(np.float32)
        ctrl.depth_time = 0.0
        history = ctrl.obs.push(ctrl.obs.frame(ctrl.quat, ctrl.gyro, ctrl.q, ctrl.dq, np.zeros(3), ctrl.last_action))
        depth = ctrl.depth_proc(ctrl.raw_depth)
        step, fwd, cmd = [], [], []
        for i in range(args.steps + 100):
            t0 = time.perf_counter()
            ctrl.policy_step(0.0)
            t1 = time.perf_counter()
            policy(history, depth)
            t2 = time.perf_counter()
            ctrl.lowcmd()
            t3 = time.perf_counter()
            if i >= 100:  # warm-up
                step.append(t1 - t0)
                fwd.append(t2 - t1)
                cmd.append(t3 - t2)
        assert not ctrl.sm.trips, ctrl.sm.trips
    ms = lambda a, p: float(np.percentile(np.array(a) * 1e3, p))  # noqa: E731
    res = {"step_median_ms": ms(step, 50), "step_p99_ms": ms(step, 99), "forward_median_ms": ms(fwd, 50),
           "forward_p99_ms": ms(fwd, 99), "lowcmd_median_ms": ms(cmd, 50),
           "ratio_step_vs_forward": ms(step, 50) / ms(fwd, 50), "steps": args.steps}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
