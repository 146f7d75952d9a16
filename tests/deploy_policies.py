"""Small ONNX policies in train's policy.onnx signature, for the deploy tests and benchmark.

``stand``: the obs-only balance feedback of tests/test_sim_env.py, linearised (pitch ~ g_x, lean ~ g_y
for small tilts) into one linear map of the newest frame; ``fall``: large constant actions.
Both carry train's deploy metadata (shared.g1), optionally in a permuted joint order.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import onnx
import torch

from shared import g1, policy_obs


def g1_metadata(order: list[str] | None = None, gait_clock: bool = False,
                gait_reference: np.ndarray | None = None, stand_amplitude: float | None = None) -> dict:
    """train's ``deploy_metadata`` fields, with every joint array in ``order`` (default: SDK order);
    ``gait_reference`` [40, 29] (policy order, 0.8 s at 0.02 s, 0.5 m/s) makes the action a residual around it,
    stepping in place at ``stand_amplitude`` (left out: a policy exported before the field)."""
    order = list(order or g1.JOINT_NAMES)
    idx = [g1.JOINT_INDEX[n] for n in order]
    a = g1.ACTUATORS
    return {"joint_names": order, "kp": a.kp[idx].tolist(), "kd": a.kd[idx].tolist(),
            "effort_limit": a.effort_limit[idx].tolist(), "action_scale": a.action_scale[idx].tolist(),
            "default_joint_pos": g1.DEFAULT_JOINT_POS[idx].tolist(), "control_dt": g1.CONTROL_DT, "sim_dt": g1.SIM_DT,
            "policy_obs_layout": [list(x) for x in policy_obs.layout(gait_clock)], "policy_obs_scales": policy_obs.SCALES,
            "gait": {"clock": gait_clock, "period_s": 0.8, "stance_fraction": 0.55}
            | ({"reference_cycle": np.asarray(gait_reference).tolist(), "reference_speed": 0.5,
                "reference_clip": "test"} if gait_reference is not None else {})
            | ({"stand_amplitude": stand_amplitude} if stand_amplitude is not None else {}),
            "history_frames": policy_obs.HISTORY, "actor": "test",
            "command_envelope": {"lin_vel_x": [-0.5, 1.0], "lin_vel_y": [-0.3, 0.3], "yaw_rate": [-1.0, 1.0],
                                 "stand_threshold": 0.1}}


class LinearPolicy(torch.nn.Module):
    """actions = W @ newest frame + b (the depth input, if any, is read but weighted 0)."""

    def __init__(self, w: np.ndarray, b: np.ndarray, depth: bool):
        super().__init__()
        self.w = torch.nn.Parameter(torch.as_tensor(w, dtype=torch.float32))
        self.b = torch.nn.Parameter(torch.as_tensor(b, dtype=torch.float32))
        self.depth = depth

    def forward(self, history: torch.Tensor, depth: torch.Tensor | None = None) -> torch.Tensor:
        out = history[:, -1] @ self.w.T + self.b
        if self.depth:
            out = out + 0.0 * depth.mean(dim=(1, 2, 3))[:, None]
        return out


def stand_weights(order: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(W [29, 96], b [29]) of the linearised balance feedback for joints in ``order``."""
    sl, n = policy_obs.SLICES, len(order)
    scale = g1.ACTUATORS.action_scale[[g1.JOINT_INDEX[j] for j in order]]
    w = np.zeros((n, policy_obs.OBS_DIM))
    gx, gy = sl["projected_gravity"].start, sl["projected_gravity"].start + 1
    q0 = sl["joint_pos"].start
    for side in ("left", "right"):
        ap, ar, hp = (order.index(f"{side}_{j}_joint") for j in ("ankle_pitch", "ankle_roll", "hip_pitch"))
        w[ap, q0 + ap], w[ap, gx] = -4.0, 6.0
        w[ar, q0 + ar], w[ar, gy] = -4.0, -4.0
        w[hp, gx] = 2.0
    return w / scale[:, None], np.zeros(n)


def export_policy(path: Path, kind: str = "stand", depth: bool = False, order: list[str] | None = None,
                  gait_clock: bool = False, gait_reference: np.ndarray | None = None,
                  stand_amplitude: float | None = None) -> Path:
    """Write a test policy (dynamic batch, opset 18, train's metadata) to ``path``; with ``gait_clock`` its
    frames carry the gait phase (weighted 0)."""
    order = list(order or g1.JOINT_NAMES)
    if kind == "stand":
        w, b = stand_weights(order)
    elif kind == "fall":
        w, b = np.zeros((len(order), policy_obs.OBS_DIM)), np.full(len(order), 3.0)
    else:
        raise ValueError(f"kind: {kind!r}")
    dim = policy_obs.obs_dim(gait_clock)
    w = np.concatenate([w, np.zeros((len(w), dim - w.shape[1]))], axis=1)
    model = LinearPolicy(w, b, depth).eval()
    inputs = (torch.zeros(1, policy_obs.HISTORY, dim),) + ((torch.zeros(1, 1, 18, 32),) if depth else ())
    names = ["history", "depth"] if depth else ["history"]
    path.parent.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():  # the TorchScript exporter, as shared/models/onnx_export.py (why: there)
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(model, inputs, str(path), input_names=names, output_names=["actions"], opset_version=18,
                          dynamo=False, dynamic_axes={n: {0: "batch"} for n in [*names, "actions"]}, verbose=False)
    proto = onnx.load(str(path))
    for k, v in g1_metadata(order, gait_clock, gait_reference, stand_amplitude).items():
        p = proto.metadata_props.add()
        p.key, p.value = k, json.dumps(v)
    onnx.save(proto, str(path))
    return path
