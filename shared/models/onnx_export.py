"""ONNX export of every actor: explicit history and depth inputs, actions and predicted states out.

Graph signature (batch dimension dynamic):

    inputs:  history [B, 8, 96]  float32, o_{t-7..t} oldest first, scaled as shared/policy_obs.py
             depth   [B, 1, 18, 32] float32 in [0, 1]              (models that use depth)
             height_scan [B, 1, H, W] float32 (m)                  (instead of depth: privileged teachers)
    outputs: actions [B, 29]     deterministic action (Gaussian mean)
             predicted_states [B, 2, 67]  ŝ_{t+1:t+2}             (predicting models only)

The history normaliser is inside the graph. ``export_onnx`` writes the model's layout metadata
plus any caller metadata (joint names, gains, ...) as ONNX metadata_props; non-string values are
JSON-encoded, which keeps floats at full precision (repr), not rounded.
"""

from __future__ import annotations

import copy
import json
import warnings
from pathlib import Path
from typing import Any

import onnx
import torch
import torch.nn as nn

from shared.models.policy_model import PolicyModel


class OnnxPolicy(nn.Module):
    """Export wrapper around a copy of a ``PolicyModel`` (rsl-rl's ``as_onnx`` contract)."""

    is_recurrent: bool = False

    def __init__(self, model: PolicyModel, verbose: bool = False) -> None:
        """Copy the model so exporting never touches the training instance."""
        super().__init__()
        self.verbose = verbose
        self.model = copy.deepcopy(model, memo=_forward_state_memo(model))
        self.deterministic_output = model.distribution.as_deterministic_output_module()
        self.has_depth = model.depth_group is not None and model.uses_depth
        self.predicts = model.predicts_future
        self.history_shape = (model.history_frames, model.frame_dim)
        self.depth_shape = model.depth_shape
        self.image_name = "height_scan" if model.scan_shape is not None else "depth"
        """The image input: depth, or a teacher's height scan [B, 1, H, W] (x-major grid)."""

    def forward(self, history: torch.Tensor, depth: torch.Tensor | None = None) -> Any:
        """(history, depth) -> actions, or (actions, predicted_states) for predicting models."""
        raw, predicted = self.model.policy_outputs(history, depth if self.has_depth else None)
        actions = self.deterministic_output(raw)
        if self.predicts:
            return actions, predicted
        return actions

    def get_dummy_inputs(self) -> tuple[torch.Tensor, ...]:
        """Zeros of batch 1 in the input layout."""
        history = torch.zeros(1, *self.history_shape)
        if self.has_depth:
            return history, torch.zeros(1, *self.depth_shape)  # type: ignore[misc]
        return (history,)

    @property
    def input_names(self) -> list[str]:
        """ONNX input names."""
        return ["history", self.image_name] if self.has_depth else ["history"]

    @property
    def output_names(self) -> list[str]:
        """ONNX output names."""
        return ["actions", "predicted_states"] if self.predicts else ["actions"]


def _forward_state_memo(model: nn.Module) -> dict[int, Any]:
    """deepcopy memo that maps per-forward state (graph tensors, torch distributions) to None.

    Such state (``predicted_states``, the distribution's current ``Normal``) is not part of the
    model and graph tensors cannot be deep-copied.
    """
    memo: dict[int, Any] = {}
    for module in model.modules():
        for value in vars(module).values():
            if isinstance(value, torch.distributions.Distribution) or (
                isinstance(value, torch.Tensor) and not isinstance(value, nn.Parameter)
            ):
                memo[id(value)] = None
    return memo


def _metadata_value(value: Any) -> str:
    """Strings as is; everything else as JSON (floats keep full repr precision)."""
    if isinstance(value, str):
        return value
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().tolist()
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        value = value.tolist()
    return json.dumps(value)


def export_onnx(model: PolicyModel, path: str | Path, metadata: dict[str, Any] | None = None) -> Path:
    """Export ``model`` to ``path`` (opset 18, dynamic batch) with layout + caller metadata; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    wrapper = model.as_onnx().cpu().eval()
    inputs = wrapper.get_dummy_inputs()
    tmp = path.with_name(path.name + ".tmp")
    # The TorchScript exporter, not dynamo's: on these graphs it takes 0.05-0.4 s against 2-6.5 s (plus
    # ~5 s importing onnxscript on first use), and every stage run and test exports; both match torch to
    # < 1e-6 (tests/test_train_models.py). torch is pinned (2.13), where it is deprecated, not removed.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # the exporter's own notices, scoped to this call
        torch.onnx.export(
            wrapper,
            inputs,
            str(tmp),
            input_names=wrapper.input_names,
            output_names=wrapper.output_names,
            opset_version=18,
            dynamo=False,
            dynamic_axes={name: {0: "batch"} for name in [*wrapper.input_names, *wrapper.output_names]},
            verbose=False,
        )
    proto = onnx.load(str(tmp))
    entries = {**model.onnx_metadata(), "inputs": ", ".join(wrapper.input_names),
               "outputs": ", ".join(wrapper.output_names), **(metadata or {})}
    del proto.metadata_props[:]
    for key, value in entries.items():
        prop = proto.metadata_props.add()
        prop.key = str(key)
        prop.value = _metadata_value(value)
    onnx.save(proto, str(tmp))
    tmp.replace(path)
    return path
