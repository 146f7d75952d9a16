"""Write a bundle: the batch-1 ONNX with the bundle inside its metadata, bundle.yaml, README.md, manifest.json."""

from __future__ import annotations

import json
import subprocess
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import onnxruntime as ort
import yaml

from shared import g1
from shared.config import build
from shared.sim.config import EnvConfig

from .config import DeployConfig
from .runtime.bundle import BUNDLE_YAML, FORMAT
from .runtime.controller import LOWCMD_DT
from .runtime.g1_motors import SDK_INDEX
from .runtime.manifest import write_manifest

REQUIRED_METADATA = ("joint_names", "kp", "kd", "default_joint_pos", "action_scale", "effort_limit", "control_dt",
                     "policy_obs_layout", "policy_obs_scales", "history_frames")
"""ONNX metadata every policy must carry (train's ``deploy_metadata``): the gains it was trained with."""
OPSETS = (17, 18)


class PolicyError(ValueError):
    """The policy file is unusable; the message names the file and the field."""


def read_policy(path: Path) -> tuple[onnx.ModelProto, dict[str, Any]]:
    """(model, decoded metadata) of an exported policy, checked for opset, I/O names and metadata."""
    try:
        model = onnx.load(str(path))
    except Exception as exc:  # onnx raises DecodeError and others on a broken file
        raise PolicyError(f"{path}: not a readable ONNX model ({exc})") from None
    opset = next((o.version for o in model.opset_import if o.domain in ("", "ai.onnx")), None)
    if opset not in OPSETS:
        raise PolicyError(f"{path}: opset {opset}, the robot runtime takes {list(OPSETS)}")
    inputs = [i.name for i in model.graph.input]
    if inputs[:1] != ["history"] or not set(inputs) <= {"history", "depth"}:
        raise PolicyError(f"{path}: inputs {inputs}, expected history (and depth)")
    if model.graph.output[0].name != "actions":
        raise PolicyError(f"{path}: first output {model.graph.output[0].name!r}, expected 'actions'")
    meta = {}
    for p in model.metadata_props:
        try:
            meta[p.key] = json.loads(p.value)
        except ValueError:
            meta[p.key] = p.value
    missing = [k for k in REQUIRED_METADATA if k not in meta]
    if missing:
        raise PolicyError(f"{path}: metadata lacks {missing} (export it with train's deploy metadata)")
    n = len(meta["joint_names"])
    for k in ("kp", "kd", "default_joint_pos", "action_scale", "effort_limit"):
        if not isinstance(meta[k], list) or len(meta[k]) != n:
            raise PolicyError(f"{path}: metadata {k}: expected {n} values (one per joint_names entry)")
    unknown = [j for j in meta["joint_names"] if j not in SDK_INDEX]
    if unknown:
        raise PolicyError(f"{path}: metadata joint_names: not G1 joints: {unknown}")
    driven = meta.get("action_joints", meta["joint_names"])
    if driven != meta["joint_names"]:  # the runtime maps one action entry per joint_names entry
        raise PolicyError(f"{path}: metadata action_joints: the policy drives {len(driven)} of the {n} joints "
                          "(train's env.action_joints); the deploy runtime needs one action per joint: "
                          "train it with env.action_joints: null")
    return model, meta


def batch_one(model: onnx.ModelProto) -> onnx.ModelProto:
    """A copy with the batch dimension of every graph input and output fixed to 1."""
    out = onnx.ModelProto()
    out.CopyFrom(model)
    for v in (*out.graph.input, *out.graph.output):
        dim = v.type.tensor_type.shape.dim[0]
        dim.Clear()
        dim.dim_value = 1
    return out


def env_config(train_cfg: Path | None) -> EnvConfig:
    """The training env config from train_cfg.json (``stage.env``), else the defaults."""
    if train_cfg is None:
        return EnvConfig()
    try:
        env = json.loads(train_cfg.read_text())["stage"]["env"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise PolicyError(f"{train_cfg}: no stage.env in it ({exc})") from None
    return build(EnvConfig, env, f"{train_cfg.name}:stage.env")


def git_commit(root: Path) -> str:
    """HEAD of the repo at ``root`` (+ "-dirty" with uncommitted changes), or "unknown" outside git."""
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("-dirty" if dirty else "")


def _stand_threshold(meta: dict) -> float:
    try:
        return float(meta["command_envelope"]["stand_threshold"])
    except (KeyError, TypeError, ValueError):
        raise PolicyError("metadata command_envelope.stand_threshold: needed by the gait reference's amplitude") from None


def gait_clock(meta: dict, terms: list[dict]) -> dict:
    """{"gait_clock": period and stance} for a policy that observes the gait phase, else {}."""
    gait = meta.get("gait") or {}
    observed = any(t["name"] == "gait_phase" for t in terms)
    if observed != bool(gait.get("clock", False)):
        raise PolicyError("metadata gait.clock and policy_obs_layout disagree about the gait_phase term")
    if not observed:
        return {}
    out = {"period_s": float(gait["period_s"]), "stance_fraction": float(gait["stance_fraction"]),
           "phase": "control steps since the policy started x dt / period, mod 1"}
    if "turn_cycle" in gait:  # refused, not dropped: the robot would follow another target than the env did
        raise PolicyError(f"metadata gait.turn_cycle: the policy's PD target adds a turn cycle (env.gait.turn_clips "
                          f"{gait.get('turn_clips')}), which the robot runtime does not run; deploy a policy trained "
                          "without it")
    if "reference_cycle" in gait:  # the action is a residual around this cycle (shared/sim/gait.py)
        cycle = np.asarray(gait["reference_cycle"], dtype=float)
        steps = float(gait["period_s"]) / float(meta["control_dt"])
        if cycle.ndim != 2 or cycle.shape[1] != len(meta["joint_names"]) or abs(cycle.shape[0] - steps) > 1e-6:
            raise PolicyError(f"metadata gait.reference_cycle: expected [{steps:g}, {len(meta['joint_names'])}] "
                              f"offsets, got shape {list(cycle.shape)}")
        out["reference"] = {
            "clip": str(gait.get("reference_clip", "")), "speed": float(gait["reference_speed"]),
            "target": "default_pos + amplitude x offsets[step mod K] + action_scale x action, step = the frame "
                      "the target is for (steps since start + 1)",
            "amplitude": "max(clip(|command vx, vy| / speed, 0, 1), stand_amplitude); stand_amplitude when "
                         "|command| <= stand_threshold",
            "stand_threshold": _stand_threshold(meta),
            # a policy exported before the field stood on the default pose under a stand command
            "stand_amplitude": float(gait.get("stand_amplitude", 0.0)),
            "offsets": [[float(x) for x in row] for row in cycle]}
    return {"gait_clock": out}


def bundle_doc(meta: dict, env: EnvConfig, cfg: DeployConfig, inputs: dict[str, list[int]], outputs: list[str],
               opset: int, provenance: dict) -> dict:
    """The bundle.yaml mapping (floats at full precision: yaml writes repr)."""
    names = meta["joint_names"]
    joints = []
    for i, name in enumerate(names):
        k = g1.JOINT_INDEX[name]
        joints.append({"name": name, "sdk_index": SDK_INDEX[name], "kp": float(meta["kp"][i]),
                       "kd": float(meta["kd"][i]), "default_pos": float(meta["default_joint_pos"][i]),
                       "action_scale": float(meta["action_scale"][i]), "effort_limit": float(meta["effort_limit"][i]),
                       "lower": float(g1.JOINT_LOWER[k]), "upper": float(g1.JOINT_UPPER[k])})
    scales = meta["policy_obs_scales"]
    terms = [{"name": n, "width": int(w), "scale": float(scales[n])} for n, w in meta["policy_obs_layout"]]
    cc, d = env.commands, env.depth
    ce = meta.get("command_envelope")
    if isinstance(ce, dict):  # what the policy was trained on (train's curriculum ranges when it stopped)
        try:
            command = {"vx": [float(v) for v in ce["lin_vel_x"]], "vy": [float(v) for v in ce["lin_vel_y"]],
                       "yaw_rate": [float(v) for v in ce["yaw_rate"]], "source": "policy metadata"}
        except (KeyError, TypeError, ValueError):
            raise PolicyError("metadata command_envelope: expected lin_vel_x, lin_vel_y, yaw_rate ranges") from None
    else:  # older exports: the goal-directed command's ranges
        command = {"vx": [0.0, float(cc.lin_vel_x[1])], "vy": [-float(cc.lin_vel_y_max), float(cc.lin_vel_y_max)],
                   "yaw_rate": [-float(cc.yaw_rate_max), float(cc.yaw_rate_max)], "source": "env config"}
    depth = {"enabled": "depth" in inputs}
    if depth["enabled"]:
        depth |= {
            "width": d.width, "height": d.height, "fov_x_deg": d.fov_x_deg, "fov_y_deg": d.fov_y_deg,
            "crop": {"top": d.crop_top, "bottom": d.crop_bottom, "left": d.crop_left, "right": d.crop_right},
            "blur": {"enabled": d.blur, "kernel": 3, "sigma": 1.0, "edges": "replicate"},
            "near": d.near, "far": d.far, "holes": "far (as training's dropout)",
            "normalisation": "(clip(depth, near, far) - near) / (far - near)", "value": "distance to the image plane (m)",
            "update_every": d.update_every, "update_hz": 1.0 / float(meta["control_dt"]) / d.update_every,
            "latency": {"training_frames": [0, 1] if d.noise.latency else [0, 0],
                        "training_probability": d.noise.latency_prob if d.noise.latency else 0.0,
                        "runtime": "newest frame at each policy step"},
            "extrinsics": {"frame": g1.TORSO_BODY, "pos": [float(x) for x in g1.CAMERA_POS],
                           "rpy": [float(x) for x in g1.CAMERA_RPY], "looks_along": "+x of the rpy frame"},
            "output_shape": list(inputs["depth"][1:])}
        if list(d.out_shape) != list(inputs["depth"][2:]):
            raise PolicyError(f"depth: the training crop gives {list(d.out_shape)} but the policy takes "
                              f"{list(inputs['depth'][2:])}")
    return {
        "format": FORMAT,
        "policy": {"file": "policy.onnx", "inputs": inputs, "outputs": outputs, "opset": opset,
                   "actor": meta.get("actor", "unknown")},
        "joints": joints,
        "action": {"clip": float(env.action_clip), "target": "default_pos + action_scale * clip(action, -clip, clip)"},
        "observation": {"terms": terms, "noise": "none (the runtime adds none)",
                        "history": {"frames": int(meta["history_frames"]), "order": "oldest first",
                                    "fill_at_start": "every slot = the first frame"}} | gait_clock(meta, terms),
        "command": command,
        "depth": depth,
        "control": {"dt": float(meta["control_dt"]), "sim_dt": float(meta.get("sim_dt", g1.SIM_DT)),
                    "lowcmd_dt": LOWCMD_DT, "ramp_s": float(cfg.ramp_s)},
        "safety": asdict(cfg.safety),
        "provenance": provenance,
    }


README = """# ParkourFormer deploy bundle

Verified by `manifest.json` (SHA-256 of every file) before every start; the runtime refuses a changed
or incomplete bundle. Gate: `sim2sim.json` ({verdict}).

On the robot PC (Python >= 3.11, no torch needed), from a checkout of the project:

```bash
pip install '.[robot]'            # add '.[robot,realsense]' for a depth policy on x86_64
python -m stages.deploy.runtime {name} --live --interface eth0
```

Without `--live` it is a dry run (LowCmd on `rt/deploy/lowcmd_dry_run`, loopback only). Remote: start =
ramp to the default pose (2 s), A = policy, select = damping, B = e-stop. Release Unitree's high-level
motion service first. Sim: `python -m stages.deploy.sim_bridge {name}` and `--sim` instead of `--live`.
"""


def write_bundle(out: Path, policy: Path, train_cfg: Path | None, cfg: DeployConfig, provenance: dict) -> dict:
    """Write policy.onnx, bundle.yaml and README.md into ``out``; the bundle doc (manifest: ``finish``)."""
    model, meta = read_policy(policy)
    env = env_config(train_cfg)
    fixed = batch_one(model)
    inputs = {i.name: [d.dim_value for d in i.type.tensor_type.shape.dim] for i in fixed.graph.input}
    outputs = [o.name for o in fixed.graph.output]
    opset = next(o.version for o in fixed.opset_import if o.domain in ("", "ai.onnx"))
    doc = bundle_doc(meta, env, cfg, inputs, outputs, opset, provenance)
    del fixed.metadata_props[:]
    for k, v in {**{k: json.dumps(v) if not isinstance(v, str) else v for k, v in meta.items()},
                 "deploy_bundle": json.dumps(doc)}.items():
        p = fixed.metadata_props.add()
        p.key, p.value = k, v
    onnx.checker.check_model(fixed)
    onnx.save(fixed, str(out / "policy.onnx"))
    _smoke(out / "policy.onnx", inputs)
    (out / BUNDLE_YAML).write_text(yaml.safe_dump(doc, sort_keys=False, width=120))
    return doc


def _smoke(path: Path, inputs: dict[str, list[int]]) -> None:
    """One onnxruntime forward on zeros: the batch-1 graph loads and gives finite actions."""
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    feed = {k: np.zeros(v, np.float32) for k, v in inputs.items()}
    actions = sess.run(["actions"], feed)[0]
    if actions.shape[0] != 1 or not np.isfinite(actions).all():
        raise PolicyError(f"{path}: a forward on zeros gave {actions.shape} / non-finite actions")


def finish(out: Path, name: str, verdict: str) -> dict[str, str]:
    """README.md, then manifest.json over every file (written last)."""
    (out / "README.md").write_text(README.format(name=name, verdict=verdict))
    return write_manifest(out)


def provenance(root: Path, deps: dict[str, Path], lock_stages: dict) -> dict:
    """Git commit, and per dep its blake3 now and the hash the lock recorded for it (with the producing stage)."""
    from shared.pipeline.hashing import hash_file

    arts = {}
    for rel, path in deps.items():
        rec = {"blake3": hash_file(path)}
        for stage, srec in lock_stages.items():
            if rel in srec.get("outs", {}):
                rec |= {"stage": stage, "lock_blake3": srec["outs"][rel].get("hash"),
                        "stage_finished_at": srec.get("finished_at")}
        arts[rel] = rec
    stages = {k: {"profile": v.get("profile"), "code_blake3": v.get("code", {}).get("hash")}
              for k, v in lock_stages.items() if any(r.get("stage") == k for r in arts.values())}
    return {"git_commit": git_commit(root), "artifacts": arts, "stages": stages}
