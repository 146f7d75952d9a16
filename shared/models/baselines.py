"""The baselines of the paper's Table 1, on the same inputs as ParkourFormer (history + depth).

- ``MLPActor``: 1-MLP, one MLP over [history; z_t].
- ``MoEActor``: 4-MLP MoE, 4 expert MLPs mixed by a softmax gating network.
- ``TransformerActor``: vanilla Transformer, self-attention over the 8 history tokens and the
  depth token; no query, no prediction head, no conditional FFN.

All use the same depth encoder F_RGB-D as ParkourFormer so that Table 1 compares the policy
backbones, not the perception.
"""

from __future__ import annotations

import torch
import torch.nn as nn
from rsl_rl.modules import MLP
from tensordict import TensorDict

from shared import policy_obs
from shared.models.attention import HistoryMemory, SelfAttentionLayer
from shared.models.depth_encoder import DepthEncoder
from shared.models.policy_model import PolicyModel


class MLPActor(PolicyModel):
    """1-MLP: MLP([normalised history (768); z_t (128)]) -> action mean."""

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        hidden_dims: tuple[int, ...] | list[int] = (512, 256, 128),
        activation: str = "elu",
        depth_token_dim: int = 128,
        depth_encoder_cfg: dict | None = None,
        history_frames: int = policy_obs.HISTORY,
        frame_dim: int = policy_obs.OBS_DIM,
        obs_normalization: bool = True,
        distribution_cfg: dict | None = None,
        scan_shape: tuple[int, int] | list[int] | None = None,
    ) -> None:
        """Depth encoder (token only) and one MLP."""
        super().__init__(
            obs, obs_groups, obs_set, output_dim, history_frames=history_frames, frame_dim=frame_dim,
            obs_normalization=obs_normalization, distribution_cfg=distribution_cfg, scan_shape=scan_shape,
        )
        self.depth_encoder = DepthEncoder(
            self.depth_shape, token_dim=depth_token_dim, context_dim=0, **(depth_encoder_cfg or {})  # type: ignore[arg-type]
        )
        self.mlp = MLP(history_frames * frame_dim + depth_token_dim, self.distribution.input_dim,
                       list(hidden_dims), activation)
        self.distribution.init_mlp_weights(self.mlp)

    def policy_outputs(self, history: torch.Tensor, depth: torch.Tensor | None) -> tuple[torch.Tensor, None]:
        """history [B, 8, 96], depth [B, 1, 18, 32] -> (MLP output, None)."""
        depth_token, _ = self.depth_encoder(depth)
        latent = torch.cat([self.normalize_history(history).flatten(-2), depth_token], dim=-1)
        return self.mlp(latent), None


class MoEActor(PolicyModel):
    """4-MLP MoE: sum_e softmax(gate(x))_e * expert_e(x), x = [normalised history; z_t]."""

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        num_experts: int = 4,
        expert_hidden_dims: tuple[int, ...] | list[int] = (256, 128, 64),
        gate_hidden_dims: tuple[int, ...] | list[int] = (128,),
        activation: str = "elu",
        depth_token_dim: int = 128,
        depth_encoder_cfg: dict | None = None,
        history_frames: int = policy_obs.HISTORY,
        frame_dim: int = policy_obs.OBS_DIM,
        obs_normalization: bool = True,
        distribution_cfg: dict | None = None,
        scan_shape: tuple[int, int] | list[int] | None = None,
    ) -> None:
        """Depth encoder, ``num_experts`` expert MLPs (Instinct: 256-128-64) and the gating MLP."""
        super().__init__(
            obs, obs_groups, obs_set, output_dim, history_frames=history_frames, frame_dim=frame_dim,
            obs_normalization=obs_normalization, distribution_cfg=distribution_cfg, scan_shape=scan_shape,
        )
        if num_experts < 1:
            raise ValueError(f"MoEActor: num_experts must be >= 1, got {num_experts}")
        self.depth_encoder = DepthEncoder(
            self.depth_shape, token_dim=depth_token_dim, context_dim=0, **(depth_encoder_cfg or {})  # type: ignore[arg-type]
        )
        in_dim = history_frames * frame_dim + depth_token_dim
        self.experts = nn.ModuleList(
            MLP(in_dim, self.distribution.input_dim, list(expert_hidden_dims), activation) for _ in range(num_experts)
        )
        for expert in self.experts:
            self.distribution.init_mlp_weights(expert)
        self.gate = MLP(in_dim, num_experts, list(gate_hidden_dims), activation)
        """Gating network: logits over experts."""

    def _latent(self, history: torch.Tensor, depth: torch.Tensor | None) -> torch.Tensor:
        depth_token, _ = self.depth_encoder(depth)
        return torch.cat([self.normalize_history(history).flatten(-2), depth_token], dim=-1)

    def expert_weights(self, history: torch.Tensor, depth: torch.Tensor | None) -> torch.Tensor:
        """Softmax gate [B, E] (for logging expert use)."""
        return torch.softmax(self.gate(self._latent(history, depth)), dim=-1)

    def policy_outputs(self, history: torch.Tensor, depth: torch.Tensor | None) -> tuple[torch.Tensor, None]:
        """history [B, 8, 96], depth [B, 1, 18, 32] -> (gated mixture of expert outputs, None)."""
        latent = self._latent(history, depth)
        weights = torch.softmax(self.gate(latent), dim=-1)  # [B, E]
        outputs = torch.stack([expert(latent) for expert in self.experts], dim=1)  # [B, E, ...]
        weights = weights.reshape(*weights.shape, *([1] * (outputs.dim() - 2)))
        return (weights * outputs).sum(dim=1), None


class TransformerActor(PolicyModel):
    """Vanilla Transformer: self-attention over [M_t (8 tokens); depth token] -> action head."""

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        token_dim: int = 128,
        num_layers: int = 2,
        num_heads: int = 4,
        ffn_hidden_dim: int = 256,
        depth_encoder_cfg: dict | None = None,
        action_hidden_dims: tuple[int, ...] | list[int] = (256, 128),
        activation: str = "elu",
        history_frames: int = policy_obs.HISTORY,
        frame_dim: int = policy_obs.OBS_DIM,
        obs_normalization: bool = True,
        distribution_cfg: dict | None = None,
        scan_shape: tuple[int, int] | list[int] | None = None,
    ) -> None:
        """Memory tokens, depth token with its own type embedding, L pre-LN layers, action head."""
        super().__init__(
            obs, obs_groups, obs_set, output_dim, history_frames=history_frames, frame_dim=frame_dim,
            obs_normalization=obs_normalization, distribution_cfg=distribution_cfg, scan_shape=scan_shape,
        )
        self.memory = HistoryMemory(frame_dim, token_dim, history_frames)
        self.depth_encoder = DepthEncoder(
            self.depth_shape, token_dim=token_dim, context_dim=0, **(depth_encoder_cfg or {})  # type: ignore[arg-type]
        )
        self.depth_type = nn.Parameter(torch.zeros(token_dim))
        """Learned embedding that marks the depth token apart from the history tokens."""
        self.layers = nn.ModuleList(SelfAttentionLayer(token_dim, num_heads, ffn_hidden_dim) for _ in range(num_layers))
        self.final_norm = nn.LayerNorm(token_dim)
        self.action_head = MLP(2 * token_dim, self.distribution.input_dim, list(action_hidden_dims), activation)
        """[current-frame token; depth token] after the encoder -> distribution input."""
        self.distribution.init_mlp_weights(self.action_head)

    def policy_outputs(self, history: torch.Tensor, depth: torch.Tensor | None) -> tuple[torch.Tensor, None]:
        """history [B, 8, 96], depth [B, 1, 18, 32] -> (action head output, None)."""
        _, memory = self.memory(self.normalize_history(history))  # [B, 8, D]
        depth_token, _ = self.depth_encoder(depth)  # [B, D]
        tokens = torch.cat([memory, (depth_token + self.depth_type).unsqueeze(1)], dim=1)  # [B, 9, D]
        for layer in self.layers:
            tokens = layer(tokens)
        tokens = self.final_norm(tokens)
        return self.action_head(torch.cat([tokens[:, -2], tokens[:, -1]], dim=-1)), None
