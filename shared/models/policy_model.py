"""The rsl-rl-lib 5.5.1 model interface shared by every actor (ParkourFormer and the Table 1 baselines).

rsl-rl builds a model as ``Class(obs, obs_groups, obs_set, output_dim, **cfg)`` and then calls
``forward(obs, masks, hidden_state, stochastic_output)``, the ``output_*`` properties,
``get_output_log_prob``, ``get_kl_divergence``, ``update_normalization``, ``reset`` and
``as_onnx``. ``PolicyModel`` implements all of that once; a subclass only maps

    history [B, 8, 96] (o_{t-7..t}, oldest first) + depth [B, 1, 18, 32]
        -> raw distribution input [B, 29] (or [B, 2, 29]) and, optionally, predicted states [B, 2, 67]

in ``policy_outputs``. The same function is what the ONNX export runs, so torch and ONNX agree.

A privileged teacher reads the height scan instead of depth: with ``scan_shape=(H, W)`` a second 1D
group of width H*W (the env's x-major scan grid) is reshaped to an image [B, 1, H, W] and takes
depth's place, so every actor (and its depth encoder) can be a teacher unchanged.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import torch
import torch.nn as nn
from rsl_rl.modules import HiddenState
from rsl_rl.modules.distribution import Distribution
from rsl_rl.utils import resolve_class, unpad_trajectories
from tensordict import TensorDict

from shared import amp_state, policy_obs
from shared.models.normalization import FlooredNormalization

DEFAULT_DISTRIBUTION = {"class_name": "GaussianDistribution", "init_std": 1.0, "std_type": "scalar"}
"""Gaussian with a learned state-independent std (rsl-rl's GaussianDistribution)."""


class PolicyModel(nn.Module, ABC):
    """Base actor: resolves the history/depth groups, normalises the history, owns the action distribution."""

    is_recurrent: bool = False
    """History is an explicit input (8 frames), so no recurrent state."""

    predicts_future: bool = False
    """Whether ``predicted_states`` holds ŝ_{t+1:t+2} after a forward pass."""

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        *,
        history_frames: int = policy_obs.HISTORY,
        frame_dim: int = policy_obs.OBS_DIM,
        obs_normalization: bool = True,
        distribution_cfg: dict | None = None,
        uses_depth: bool = True,
        scan_shape: tuple[int, int] | list[int] | None = None,
    ) -> None:
        """Resolve the observation groups of ``obs_set`` and build the output distribution."""
        super().__init__()
        self.uses_depth = uses_depth
        self.scan_shape: tuple[int, int] | None = tuple(scan_shape) if scan_shape is not None else None  # type: ignore[assignment]
        """(H, W) of a 1D height-scan group read as the terrain image (teachers), or None (depth students)."""
        """Whether the model reads the depth group (ablations without RGB-D may not)."""
        self.history_frames = history_frames
        """Frames in the policy history (8)."""
        self.frame_dim = frame_dim
        """Width of one policy frame o_t (96; 98 with the gait clock)."""
        self.output_dim = output_dim
        """Action dimension (29)."""
        self.history_group, self.depth_group = self._resolve_groups(obs, obs_groups, obs_set)
        self.depth_shape: tuple[int, int, int] | None = (
            (1, *self.scan_shape) if self.scan_shape is not None and self.depth_group is not None
            else tuple(obs[self.depth_group].shape[1:]) if self.depth_group is not None else None  # type: ignore[assignment]
        )
        """(C, H, W) of the depth image, or None without depth."""

        # One normaliser per frame feature, shared over the 8 frames: the frames have the same layout.
        self.obs_normalization = obs_normalization
        floor = (policy_obs.normalizer_floor() if frame_dim == policy_obs.OBS_DIM
                 else policy_obs.normalizer_floor(gait_clock=True) if frame_dim == policy_obs.obs_dim(gait_clock=True)
                 else [0.01] * frame_dim)
        self.obs_normalizer: nn.Module = FlooredNormalization(floor) if obs_normalization else nn.Identity()

        dist_class, dist_cfg = resolve_class(distribution_cfg or DEFAULT_DISTRIBUTION)
        self.distribution: Distribution = dist_class(output_dim, **dist_cfg)
        """rsl-rl distribution over actions; the network outputs ``distribution.input_dim``."""
        self.predicted_states: torch.Tensor | None = None
        """ŝ_{t+1:t+2} [B, 2, 67] of the last forward pass (predicting models only)."""

    # ----------------------------------------------------------------- subclass hook
    @abstractmethod
    def policy_outputs(
        self, history: torch.Tensor, depth: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """history [B, 8, 96] raw, depth [B, C, H, W] or None -> (distribution input, ŝ [B, 2, 67] or None)."""

    # ----------------------------------------------------------------- rsl-rl interface
    def forward(
        self,
        obs: TensorDict,
        masks: torch.Tensor | None = None,
        hidden_state: HiddenState = None,
        stochastic_output: bool = False,
    ) -> torch.Tensor:
        """Actions [B, 29]: sampled if ``stochastic_output`` else the distribution's deterministic output."""
        obs = unpad_trajectories(obs, masks) if masks is not None else obs
        history, depth = self.split_obs(obs)
        raw, predicted = self.policy_outputs(history, depth)
        self.predicted_states = predicted
        if stochastic_output:
            self.distribution.update(raw)
            return self.distribution.sample()
        return self.distribution.deterministic_output(raw)

    def split_obs(self, obs: TensorDict) -> tuple[torch.Tensor, torch.Tensor | None]:
        """TensorDict -> (history [B, 8, 96], depth [B, C, H, W] or None)."""
        flat = obs[self.history_group]
        history = flat.reshape(*flat.shape[:-1], self.history_frames, self.frame_dim)
        depth = obs[self.depth_group] if (self.depth_group is not None and self.uses_depth) else None
        if depth is not None and self.scan_shape is not None:
            depth = depth.reshape(*depth.shape[:-1], 1, *self.scan_shape)  # [B, K] -> [B, 1, H, W]
        return history, depth

    def normalize_history(self, history: torch.Tensor) -> torch.Tensor:
        """[B, 8, 96] -> [B, 8, 96] with the running per-feature statistics."""
        return self.obs_normalizer(history)

    def reset(self, dones: torch.Tensor | None = None, hidden_state: HiddenState = None) -> None:
        """No recurrent state to reset."""

    def get_hidden_state(self) -> HiddenState:
        """No recurrent state (``None``)."""
        return None

    def detach_hidden_state(self, dones: torch.Tensor | None = None) -> None:
        """No recurrent state to detach."""

    @property
    def output_mean(self) -> torch.Tensor:
        """Mean of the current action distribution."""
        return self.distribution.mean

    @property
    def output_std(self) -> torch.Tensor:
        """Std of the current action distribution."""
        return self.distribution.std

    @property
    def output_entropy(self) -> torch.Tensor:
        """Entropy [B] of the current action distribution."""
        return self.distribution.entropy

    @property
    def output_distribution_params(self) -> tuple[torch.Tensor, ...]:
        """Raw parameters of the current action distribution (stored for the KL)."""
        return self.distribution.params

    def get_output_log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """Log-probability [B] of ``outputs`` under the current distribution."""
        return self.distribution.log_prob(outputs)

    def get_kl_divergence(
        self, old_params: tuple[torch.Tensor, ...], new_params: tuple[torch.Tensor, ...]
    ) -> torch.Tensor:
        """KL(old || new) [B] between two parameterisations of the distribution."""
        return self.distribution.kl_divergence(old_params, new_params)

    def update_normalization(self, obs: TensorDict) -> None:
        """Update the per-frame running statistics from every frame of a batch of histories."""
        if self.obs_normalization:
            frames = obs[self.history_group].reshape(-1, self.frame_dim)  # [B * 8, 96]
            self.obs_normalizer.update(frames)  # type: ignore[operator]

    def as_onnx(self, verbose: bool = False) -> nn.Module:
        """Export wrapper: inputs (history [B, 8, 96], depth), outputs (actions, predicted_states)."""
        from shared.models.onnx_export import OnnxPolicy

        return OnnxPolicy(self, verbose)

    # ----------------------------------------------------------------- helpers
    def onnx_metadata(self) -> dict[str, str]:
        """Layout facts the robot side needs to feed the exported graph."""
        meta = {
            "model_class": f"{type(self).__module__}:{type(self).__name__}",
            "history_frames": str(self.history_frames),
            "policy_obs_layout": ", ".join(f"{n}[{s.start}:{s.stop}]" for n, s in policy_obs.slices(
                gait_clock=self.frame_dim == policy_obs.obs_dim(gait_clock=True)).items()),
            "history_order": "oldest first (o_{t-7} .. o_t)",
            "action_dim": str(self.output_dim),
        }
        if self.predicts_future:
            meta["predicted_states_layout"] = amp_state.layout_metadata()
        if self.depth_shape is not None and self.uses_depth:
            meta["depth_shape"] = "x".join(str(d) for d in self.depth_shape)
            meta["depth_range"] = "[0, 1]"
        return meta

    def _resolve_groups(
        self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str
    ) -> tuple[str, str | None]:
        """Exactly one 1D history group [N, 8*96] and at most one 2D (image) group [N, C, H, W]."""
        if obs_set not in obs_groups:
            raise ValueError(f"obs_groups has no '{obs_set}' set (have {sorted(obs_groups)})")
        one_d, two_d = [], []
        for group in obs_groups[obs_set]:
            if group not in obs:
                raise ValueError(f"obs_groups['{obs_set}']: group '{group}' not in the observations {list(obs.keys())}")
            shape = obs[group].shape
            if len(shape) == 2 and self.scan_shape is not None and shape[-1] != self.history_frames * self.frame_dim:
                h, w = self.scan_shape
                if shape[-1] != h * w:
                    raise ValueError(f"obs_groups['{obs_set}']: group '{group}' is [N, {shape[-1]}], expected the "
                                     f"height scan [N, {h * w}] (scan_shape {h} x {w})")
                two_d.append(group)
            elif len(shape) == 2:
                one_d.append(group)
            elif len(shape) == 4:
                two_d.append(group)
            else:
                raise ValueError(f"obs_groups['{obs_set}']: group '{group}' has shape {tuple(shape)}, expected 2D or 4D")
        if len(one_d) != 1:
            raise ValueError(
                f"obs_groups['{obs_set}']: {type(self).__name__} needs exactly one 1D history group, got {one_d}"
            )
        width = obs[one_d[0]].shape[-1]
        if width != self.history_frames * self.frame_dim:
            raise ValueError(
                f"obs_groups['{obs_set}']: group '{one_d[0]}' is [N, {width}], expected [N, "
                f"{self.history_frames * self.frame_dim}] ({self.history_frames} frames x {self.frame_dim})"
            )
        if len(two_d) > 1:
            raise ValueError(f"obs_groups['{obs_set}']: at most one depth group, got {two_d}")
        depth = two_d[0] if two_d else None
        if depth is None and self.uses_depth:
            raise ValueError(
                f"obs_groups['{obs_set}']: {type(self).__name__} needs a depth group [N, 1, H, W] (e.g. 'depth')"
            )
        return one_d[0], depth
