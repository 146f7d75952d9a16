"""Policies in deployment form (the mean action) for the evaluation harness: a torch actor or its ONNX export.

``TorchPolicy`` rebuilds the actor a train checkpoint was saved from (class and constructor keys from
the run's ``train_cfg.json``) and loads ``actor_state_dict`` with ``weights_only=True``.
``OnnxPolicy`` runs ``policy.onnx`` through onnxruntime on the same observations: history
[N, 8, 96] (the normaliser is inside the graph) and depth [N, 1, 18, 32].
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.utils import resolve_class
from tensordict import TensorDict

from shared import policy_obs
from shared.checkpoints import load_checkpoint


class TorchPolicy:
    """A ``PolicyModel`` actor called with ``stochastic_output=False`` (the Gaussian mean)."""

    def __init__(self, actor: torch.nn.Module):
        self.actor = actor.eval()

    def __call__(self, obs: TensorDict) -> torch.Tensor:
        with torch.inference_mode():
            return self.actor(obs, stochastic_output=False)


class OnnxPolicy:
    """An exported actor (``shared/models/onnx_export.py`` layout) run by onnxruntime on CPU."""

    def __init__(self, path: str | Path, history_group: str = "policy", depth_group: str = "depth"):
        import onnxruntime as ort

        self.path = Path(path)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1  # the env's threads own the cores between calls
        try:
            self.session = ort.InferenceSession(str(self.path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # a truncated or foreign file
            raise ValueError(f"{self.path}: not a loadable ONNX policy ({type(exc).__name__}: {exc})") from None
        self.inputs = [i.name for i in self.session.get_inputs()]
        if "history" not in self.inputs:
            raise ValueError(f"{self.path}: the graph has no 'history' input (inputs: {self.inputs})")
        self.history_group, self.depth_group = history_group, depth_group

    def __call__(self, obs: TensorDict) -> torch.Tensor:
        flat = obs[self.history_group]
        feeds = {"history": flat.reshape(len(flat), policy_obs.HISTORY, -1).cpu().numpy()}  # [N, 8, 96 or 98]
        if "depth" in self.inputs:
            feeds["depth"] = obs[self.depth_group].cpu().numpy()
        if "height_scan" in self.inputs:  # a privileged teacher's export: the x-major scan grid as an image
            scan = obs["height_scan"]
            feeds["height_scan"] = scan.reshape(len(scan), *self.session.get_inputs()[1].shape[1:]).cpu().numpy()
        actions = self.session.run(["actions"], {k: np.ascontiguousarray(v, np.float32) for k, v in feeds.items()})[0]
        return torch.from_numpy(actions)


def find_train_cfg(policy: Path) -> Path:
    """The train_cfg.json of a checkpoint or ONNX file: next to it or one folder up (artifacts/train/<instance>/)."""
    for folder in (policy.parent, policy.parent.parent):
        if (folder / "train_cfg.json").is_file():
            return folder / "train_cfg.json"
    raise FileNotFoundError(f"{policy}: no train_cfg.json next to it or in {policy.parent.parent} "
                            "(the train stage writes it; it names the actor class and the env config)")


def load_train_cfg(path: Path) -> dict[str, Any]:
    """train_cfg.json -> {"stage": ..., "rsl_rl": ...}; a malformed file raises naming it and the key."""
    try:
        cfg = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    for key in ("stage", "rsl_rl"):
        if key not in cfg:
            raise ValueError(f"{path}: missing key {key!r}")
    for key in ("actor", "obs_groups"):
        if key not in cfg["rsl_rl"]:
            raise ValueError(f"{path}: rsl_rl: missing key {key!r}")
    return cfg


def build_actor(train_cfg: dict[str, Any], obs: TensorDict, num_actions: int) -> torch.nn.Module:
    """A fresh actor of the class and constructor keys in ``train_cfg["rsl_rl"]``."""
    rl = train_cfg["rsl_rl"]
    actor_class, actor_kw = resolve_class(dict(rl["actor"]))
    return actor_class(obs, {"actor": list(rl["obs_groups"]["actor"])}, "actor", num_actions, **actor_kw)


def load_checkpoint_actor(path: Path, train_cfg: dict[str, Any], obs: TensorDict, num_actions: int) -> torch.nn.Module:
    """The actor of a train checkpoint (``actor_state_dict``), loaded with ``weights_only=True``."""
    ckpt = load_checkpoint(path)
    if "actor_state_dict" not in ckpt:
        raise ValueError(f"{path}: no actor_state_dict in the checkpoint")
    actor = build_actor(train_cfg, obs, num_actions)
    try:
        actor.load_state_dict(ckpt["actor_state_dict"])
    except RuntimeError as exc:
        raise ValueError(f"{path}: actor_state_dict does not fit {type(actor).__name__} ({exc})") from None
    return actor
