"""Depth sensor noise models (FACTS §3), each switchable with a level; applied to raw depth
[N, 1, H, W] in metres before blurring. Latency and camera-pose jitter are drawn per episode
(``DepthCamera`` holds those draws)."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def gaussian(depth: torch.Tensor, std: float, g: torch.Generator) -> torch.Tensor:
    """Add N(0, std^2) metres per pixel."""
    return depth + std * torch.randn(depth.shape, generator=g, device=depth.device)


def dropout(depth: torch.Tensor, prob: float, fill: float, g: torch.Generator) -> torch.Tensor:
    """Holes: each pixel reads ``fill`` (no return) with probability ``prob``."""
    holes = torch.rand(depth.shape, generator=g, device=depth.device) < prob
    return torch.where(holes, torch.full_like(depth, fill), depth)


def depth_edges(depth: torch.Tensor, threshold: float) -> torch.Tensor:
    """[N, 1, H, W] bool: pixels with a neighbour (4-connected) differing by more than ``threshold`` m."""
    p = F.pad(depth, (1, 1, 1, 1), mode="replicate")
    c = p[..., 1:-1, 1:-1]
    jump = torch.stack([(c - p[..., :-2, 1:-1]).abs(), (c - p[..., 2:, 1:-1]).abs(),
                        (c - p[..., 1:-1, :-2]).abs(), (c - p[..., 1:-1, 2:]).abs()]).amax(0)
    return jump > threshold


def edge_artifacts(depth: torch.Tensor, threshold: float, prob: float, fill: float, g: torch.Generator) -> torch.Tensor:
    """Stereo-shadow artifacts: pixels at depth edges read ``fill`` with probability ``prob``."""
    drop = depth_edges(depth, threshold) & (torch.rand(depth.shape, generator=g, device=depth.device) < prob)
    return torch.where(drop, torch.full_like(depth, fill), depth)
