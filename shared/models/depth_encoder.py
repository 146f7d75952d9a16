"""F_RGB-D: the small CNN over the processed depth image [B, 1, 18, 32] (FACTS §3).

It gives the depth token z_t (128), fused into the ParkourFormer query, and the terrain
context c_t, which conditions the SwiGLU FFN of every encoder layer.
"""

from __future__ import annotations

import torch
import torch.nn as nn
from rsl_rl.modules import CNN
from rsl_rl.utils import resolve_nn_activation


class DepthEncoder(nn.Module):
    """depth [B, C, H, W] -> (z_t [B, token_dim], c_t [B, context_dim] or None)."""

    def __init__(
        self,
        input_shape: tuple[int, int, int],
        token_dim: int = 128,
        context_dim: int = 64,
        channels: tuple[int, ...] | list[int] = (16, 32, 32),
        # The first conv strides 2: the image is already Gaussian-blurred (k3, sigma 1), so a
        # full-resolution layer adds little, and it cost 5x the whole encoder's update time on
        # CPU (658 vs 126 ms forward+backward for a 3072-sample minibatch, measured on 2 cores).
        strides: tuple[int, ...] | list[int] = (2, 2, 1),
        kernel_size: int = 3,
        activation: str = "elu",
    ) -> None:
        """Build the conv stack (rsl-rl's CNN, 'same' zero padding) and the token/context heads."""
        super().__init__()
        if len(channels) != len(strides):
            raise ValueError(f"depth encoder: channels {list(channels)} and strides {list(strides)} differ in length")
        c, h, w = input_shape
        self.cnn = CNN(
            input_dim=(h, w),
            input_channels=c,
            output_channels=list(channels),
            kernel_size=kernel_size,
            stride=list(strides),
            padding="zeros",
            activation=activation,
            flatten=True,
        )
        features = int(self.cnn.output_dim)  # type: ignore[arg-type]
        self.token = nn.Linear(features, token_dim)
        """Projection of the conv features to the depth token z_t."""
        self.context = (
            nn.Sequential(nn.Linear(features, context_dim), resolve_nn_activation(activation))
            if context_dim > 0
            else None
        )
        """Projection of the conv features to the terrain context c_t (absent when context_dim is 0)."""
        self.token_dim = token_dim
        self.context_dim = context_dim

    def forward(self, depth: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Encode one depth frame per sample."""
        features = self.cnn(depth)  # [B, F]
        context = self.context(features) if self.context is not None else None
        return self.token(features), context
