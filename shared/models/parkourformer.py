"""The ParkourFormer actor (paper Sec. 3.1 and 3.3).

    X_t = W1 o_{t-7..t}            [B, 8, 128]   observation tokens (x_t = X_t[:, -1], the current one)
    M_t = X_t + P                  [B, 8, 128]   positional memory
    z_t, c_t = F_RGB-D(d_t)        [B, 128], [B, 64]
    x̃_t = W2 [x_t; z_t]            [B, 128]      (W2 x_t alone in the "w/o RGB-D query" ablation)
    Q^0 = LN(W_q x̃_t)              [B, 2, 128]
    H^l = CA(Q^{l-1}, M_t) + Q^{l-1};  Q^l = FFN(LN(H^l), c_t) + LN(H^l),   l = 1..L
    ŝ_{t+1:t+2} = prediction head(Q^L)          [B, 2, 67]
    a_t ~ N(action head([Q^L; ŝ]), σ)           [B, 29]   ([Q^L] only in the "w/o future prediction" ablation)

Ablations of Table 3 are switches (stages/train/README.md maps each to the paper's sentence):
``prediction_head=False`` (w/o future prediction: no head at all, the action head on Q^L alone),
``rgbd_query=False`` and ``conditional_ffn=False`` together with no depth group (w/o RGB-D: no depth
input anywhere), ``rgbd_query=False`` alone (the narrower "depth not in the query" variant: depth still
conditions the FFN), ``future_to_action=False`` (ŝ kept and trained, not fed to the action);
"w/o supervised signal (MSE)" is the algorithm's ``prediction_cfg.loss_coef = 0``.
"""

from __future__ import annotations

import torch
import torch.nn as nn
from rsl_rl.modules import MLP
from tensordict import TensorDict

from shared import amp_state, policy_obs
from shared.models.attention import HistoryMemory, QueryEncoderLayer
from shared.models.depth_encoder import DepthEncoder
from shared.models.policy_model import PolicyModel


class ParkourFormerActor(PolicyModel):
    """Cross-attention actor with a terrain-conditioned SwiGLU FFN and a 2-step future prediction head."""

    predicts_future = True

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        token_dim: int = 128,
        num_query_tokens: int = 2,
        num_layers: int = 2,
        num_heads: int = 4,
        ffn_hidden_dim: int = 256,
        context_dim: int = 64,
        depth_encoder_cfg: dict | None = None,
        prediction_hidden_dims: tuple[int, ...] | list[int] = (256,),
        action_hidden_dims: tuple[int, ...] | list[int] = (256, 128),
        activation: str = "elu",
        rgbd_query: bool = True,
        conditional_ffn: bool = True,
        future_to_action: bool = True,
        prediction_head: bool = True,
        detach_prediction_in_action: bool = False,
        predicted_frames: int = 2,
        amp_dim: int = amp_state.AMP_DIM,
        history_frames: int = policy_obs.HISTORY,
        frame_dim: int = policy_obs.OBS_DIM,
        obs_normalization: bool = True,
        distribution_cfg: dict | None = None,
        scan_shape: tuple[int, int] | list[int] | None = None,
    ) -> None:
        """Build memory, depth encoder, query, L encoder layers, prediction and action heads.

        Args:
            rgbd_query: fuse the depth token z_t into the query (False: "w/o RGB-D query").
            conditional_ffn: condition the SwiGLU FFN on the terrain context c_t (False: plain SwiGLU).
            future_to_action: feed ŝ to the action head (False: Q^L only, ŝ still predicted and trained).
            prediction_head: build the prediction head (False: "w/o future prediction": no ŝ, no L_pred,
                the action head on Q^L alone; implies ``future_to_action=False``).
            detach_prediction_in_action: stop the PPO gradient from reaching the prediction head through
                ŝ in the action head, so ŝ is shaped only by L_pred (and the discriminator, if enabled).
        """
        super().__init__(
            obs,
            obs_groups,
            obs_set,
            output_dim,
            history_frames=history_frames,
            frame_dim=frame_dim,
            obs_normalization=obs_normalization,
            distribution_cfg=distribution_cfg,
            uses_depth=rgbd_query or conditional_ffn,
            scan_shape=scan_shape,
        )
        self.rgbd_query = rgbd_query
        self.conditional_ffn = conditional_ffn
        self.future_to_action = future_to_action and prediction_head
        self.predicts_future = prediction_head
        """Whether ŝ exists (JointPPO trains L_pred and feeds ŝ to the discriminator only then)."""
        self.detach_prediction_in_action = detach_prediction_in_action
        self.num_query_tokens = num_query_tokens
        self.predicted_frames = predicted_frames
        self.amp_dim = amp_dim

        self.memory = HistoryMemory(frame_dim, token_dim, history_frames)
        """W1 and the positional encodings."""
        self.depth_encoder = (
            DepthEncoder(
                self.depth_shape,  # type: ignore[arg-type]
                token_dim=token_dim,
                context_dim=context_dim if conditional_ffn else 0,
                **(depth_encoder_cfg or {}),
            )
            if self.uses_depth
            else None
        )
        """F_RGB-D (absent when neither the query nor the FFN uses depth)."""
        self.fusion = nn.Linear(2 * token_dim if rgbd_query else token_dim, token_dim)
        """W2: [x_t; z_t] -> x̃_t."""
        self.query = nn.Linear(token_dim, num_query_tokens * token_dim)
        """W_q: x̃_t -> 2 query tokens."""
        self.query_norm = nn.LayerNorm(token_dim)
        self.layers = nn.ModuleList(
            QueryEncoderLayer(token_dim, num_heads, ffn_hidden_dim, context_dim if conditional_ffn else 0)
            for _ in range(num_layers)
        )
        query_width = num_query_tokens * token_dim
        self.prediction_head = (
            MLP(query_width, (predicted_frames, amp_dim), list(prediction_hidden_dims), activation)
            if prediction_head
            else None
        )
        """Q^L -> ŝ_{t+1:t+2} [B, 2, 67] (None in the "w/o future prediction" ablation)."""
        action_in = query_width + (predicted_frames * amp_dim if self.future_to_action else 0)
        self.action_head = MLP(action_in, self.distribution.input_dim, list(action_hidden_dims), activation)
        """[Q^L; ŝ] -> distribution input (action mean)."""
        self.distribution.init_mlp_weights(self.action_head)

    def policy_outputs(
        self, history: torch.Tensor, depth: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """history [B, 8, 96], depth [B, 1, 18, 32] -> (action head output, ŝ [B, 2, 67] or None without a head)."""
        tokens, memory = self.memory(self.normalize_history(history))  # [B, 8, D] each
        current = tokens[:, -1]  # x_t [B, D]
        context = None
        if self.depth_encoder is not None:
            if depth is None:
                raise ValueError("ParkourFormerActor: depth input missing")
            depth_token, context = self.depth_encoder(depth)  # [B, D], [B, Dc]
            if self.rgbd_query:
                current = torch.cat([current, depth_token], dim=-1)
        fused = self.fusion(current)  # x̃_t [B, D]
        query = self.query_norm(self.query(fused).unflatten(-1, (self.num_query_tokens, -1)))  # Q^0 [B, 2, D]
        for layer in self.layers:
            query = layer(query, memory, context)
        query_flat = query.flatten(-2)  # [B, 2D]
        predicted = self.prediction_head(query_flat) if self.prediction_head is not None else None  # [B, 2, 67]
        if self.future_to_action and predicted is not None:
            future = predicted.detach() if self.detach_prediction_in_action else predicted
            head_in = torch.cat([query_flat, future.flatten(-2)], dim=-1)
        else:
            head_in = query_flat
        return self.action_head(head_in), predicted
