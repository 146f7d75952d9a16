"""The ONNX policy on onnxruntime, one thread, batch 1: (history, depth) -> action."""

from __future__ import annotations

import numpy as np
import onnxruntime as ort

from .bundle import Bundle
from .manifest import BundleError


class OnnxPolicy:
    """An inference session on the bundle's policy.onnx, checked against the bundle's I/O spec."""

    def __init__(self, bundle: Bundle, threads: int = 1):
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        self.session = ort.InferenceSession(str(bundle.policy_path), opts, providers=["CPUExecutionProvider"])
        inputs = {i.name: i.shape for i in self.session.get_inputs()}
        if set(inputs) != set(bundle.input_names):
            raise BundleError(f"{bundle.policy_path}: inputs {sorted(inputs)} but bundle.yaml lists "
                              f"{sorted(bundle.input_names)}")
        hist = inputs["history"]
        if list(hist[1:]) != [bundle.history, bundle.obs_dim]:
            raise BundleError(f"{bundle.policy_path}: history input {hist}, bundle.yaml needs "
                              f"[1, {bundle.history}, {bundle.obs_dim}]")
        self.uses_depth = "depth" in inputs
        if self.uses_depth and bundle.depth is None:
            raise BundleError(f"{bundle.policy_path}: takes a depth input but bundle.yaml has depth disabled")
        outputs = [o.name for o in self.session.get_outputs()]
        if outputs[0] != "actions":
            raise BundleError(f"{bundle.policy_path}: first output is {outputs[0]!r}, expected 'actions'")
        self.num_actions = len(bundle.joint_names)
        self._out = ["actions"]

    def __call__(self, history: np.ndarray, depth: np.ndarray | None = None) -> np.ndarray:
        """history [frames, D], depth [1, rows, cols] -> action [J] float32."""
        feed = {"history": history[None].astype(np.float32, copy=False)}
        if self.uses_depth:
            feed["depth"] = depth[None].astype(np.float32, copy=False)
        action = self.session.run(self._out, feed)[0][0]
        if action.shape != (self.num_actions,):
            raise BundleError(f"policy output: expected {self.num_actions} actions, got shape {action.shape}")
        return action
