"""Transformer blocks of ParkourFormer (paper Sec. 3.1) and of the vanilla Transformer baseline.

Plain matmul/softmax attention rather than ``nn.MultiheadAttention``: it exports to ONNX as a
handful of standard ops and matches torch to float rounding.
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F


def sinusoidal_positions(length: int, dim: int) -> torch.Tensor:
    """[length, dim] sine/cosine positional encodings (Vaswani et al.)."""
    position = torch.arange(length, dtype=torch.float32).unsqueeze(1)
    freq = torch.exp(torch.arange(0, dim, 2, dtype=torch.float32) * (-math.log(10000.0) / dim))
    pe = torch.zeros(length, dim)
    pe[:, 0::2] = torch.sin(position * freq)
    pe[:, 1::2] = torch.cos(position * freq[: dim // 2])
    return pe


class HistoryMemory(nn.Module):
    """X_t = W1 o_{t-7..t} [B, 8, D] and the positional memory M_t = X_t + P [B, 8, D]."""

    def __init__(self, frame_dim: int, token_dim: int, frames: int) -> None:
        """W1 is shared over frames; P is learned, initialised to sinusoids so order is known from step 0."""
        super().__init__()
        self.w1 = nn.Linear(frame_dim, token_dim)
        """Observation token projection W1."""
        self.positions = nn.Parameter(sinusoidal_positions(frames, token_dim))
        """Positional encodings P [8, D], oldest frame first."""

    def forward(self, history: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """history [B, 8, 96] (normalised) -> (X_t [B, 8, D], M_t [B, 8, D])."""
        tokens = self.w1(history)
        return tokens, tokens + self.positions


class MultiHeadAttention(nn.Module):
    """Scaled dot-product attention of queries [B, Lq, D] over a memory [B, Lk, D]."""

    def __init__(self, dim: int, num_heads: int) -> None:
        """Q, fused K/V and output projections."""
        super().__init__()
        if dim % num_heads != 0:
            raise ValueError(f"attention: token dim {dim} is not divisible by num_heads {num_heads}")
        self.num_heads = num_heads
        self.head_dim = dim // num_heads
        self.query = nn.Linear(dim, dim)
        self.key_value = nn.Linear(dim, 2 * dim)
        self.out = nn.Linear(dim, dim)

    def forward(self, query: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        """CA(Q, M) [B, Lq, D]; self-attention when ``memory`` is ``query``."""
        q = self.query(query).unflatten(-1, (self.num_heads, self.head_dim)).transpose(1, 2)  # [B, h, Lq, dh]
        k, v = self.key_value(memory).chunk(2, dim=-1)
        k = k.unflatten(-1, (self.num_heads, self.head_dim)).transpose(1, 2)  # [B, h, Lk, dh]
        v = v.unflatten(-1, (self.num_heads, self.head_dim)).transpose(1, 2)
        weights = torch.softmax(q @ k.transpose(-1, -2) * (1.0 / math.sqrt(self.head_dim)), dim=-1)
        return self.out((weights @ v).transpose(1, 2).flatten(-2))  # [B, Lq, D]


class ConditionalSwiGLU(nn.Module):
    """FFN(x, c) = W5(SiLU(W3 x + C1 c) ⊙ (W4 x + C2 c)), the terrain-conditioned SwiGLU (paper Eq. 5).

    No biases, exactly as the formula; with ``context_dim`` 0 it is the plain SwiGLU
    W5(SiLU(W3 x) ⊙ W4 x) (the ablation without terrain conditioning).
    """

    def __init__(self, dim: int, hidden_dim: int, context_dim: int) -> None:
        """W3, W4: D -> hidden; W5: hidden -> D; C1, C2: context -> hidden."""
        super().__init__()
        self.w3 = nn.Linear(dim, hidden_dim, bias=False)
        self.w4 = nn.Linear(dim, hidden_dim, bias=False)
        self.w5 = nn.Linear(hidden_dim, dim, bias=False)
        self.c1 = nn.Linear(context_dim, hidden_dim, bias=False) if context_dim > 0 else None
        """Context modulation of the gate branch (C1)."""
        self.c2 = nn.Linear(context_dim, hidden_dim, bias=False) if context_dim > 0 else None
        """Context modulation of the value branch (C2)."""

    def forward(self, x: torch.Tensor, context: torch.Tensor | None) -> torch.Tensor:
        """x [B, L, D], c [B, Dc] (one context per sample, broadcast over tokens) -> [B, L, D]."""
        gate = self.w3(x)
        value = self.w4(x)
        if self.c1 is not None and self.c2 is not None:
            if context is None:
                raise ValueError("ConditionalSwiGLU: built with a context but called without one")
            gate = gate + self.c1(context).unsqueeze(-2)
            value = value + self.c2(context).unsqueeze(-2)
        return self.w5(F.silu(gate) * value)


class QueryEncoderLayer(nn.Module):
    """One ParkourFormer layer: H = CA(Q, M) + Q;  Q' = FFN(LN(H), c) + LN(H)."""

    def __init__(self, dim: int, num_heads: int, ffn_hidden_dim: int, context_dim: int) -> None:
        """Cross-attention, the LayerNorm of H and the conditional FFN."""
        super().__init__()
        self.cross_attention = MultiHeadAttention(dim, num_heads)
        self.norm = nn.LayerNorm(dim)
        self.ffn = ConditionalSwiGLU(dim, ffn_hidden_dim, context_dim)

    def forward(self, query: torch.Tensor, memory: torch.Tensor, context: torch.Tensor | None) -> torch.Tensor:
        """query [B, 2, D], memory [B, 8, D], context [B, Dc] -> next query [B, 2, D]."""
        h = self.cross_attention(query, memory) + query
        h = self.norm(h)
        return self.ffn(h, context) + h


class SelfAttentionLayer(nn.Module):
    """Pre-LN Transformer encoder layer with a plain (unconditioned) GELU FFN, for the vanilla baseline."""

    def __init__(self, dim: int, num_heads: int, ffn_hidden_dim: int) -> None:
        """Self-attention and a two-layer FFN, each behind a LayerNorm and a residual."""
        super().__init__()
        self.norm1 = nn.LayerNorm(dim)
        self.attention = MultiHeadAttention(dim, num_heads)
        self.norm2 = nn.LayerNorm(dim)
        self.ffn = nn.Sequential(nn.Linear(dim, ffn_hidden_dim), nn.GELU(), nn.Linear(ffn_hidden_dim, dim))

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        """tokens [B, L, D] -> [B, L, D]."""
        x = self.norm1(tokens)
        tokens = tokens + self.attention(x, x)
        return tokens + self.ffn(self.norm2(tokens))
