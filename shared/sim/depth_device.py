"""The depth camera's two kernels on the torch device, through Warp (the warp backend's depth path).

``DeviceDepth.cast`` and ``.process`` take and return torch tensors on the env's device and launch
``raycast_warp`` / ``depth_image_warp`` on it (zero-copy ``wp.from_torch`` views, torch's stream on
CUDA): no host copy of poses or images, unlike the numba path that runs on host arrays.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import warp as wp

from shared.sim import depth_image_warp, raycast_warp, warp_runtime
from shared.sim.raycast import BLOCK, TerrainBlocks


class DeviceDepth:
    """Ray cast and image processing of N envs' depth on ``device`` (warp kernels)."""

    def __init__(self, blocks: TerrainBlocks, grid: tuple[float, float, float], rays: np.ndarray, near: float,
                 far: float, device: torch.device | str):
        warp_runtime.init()
        self.device = torch.device(device)
        dev = lambda a: torch.as_tensor(np.ascontiguousarray(a), device=self.device)  # noqa: E731
        self._corners, self._low, self._top = dev(blocks.corners), dev(blocks.low), dev(blocks.top)
        self._ny, self._nx = blocks.shape
        self._origin_x, self._origin_y, res = grid
        self._inv = 1.0 / res
        self._rays = dev(np.asarray(rays, np.float64))
        self.near, self.far = float(near), float(far)
        reach = far * float(np.sqrt((np.asarray(rays, np.float64) ** 2).sum(-1)).max())  # as cast_depth
        self._w = int(math.ceil(reach * self._inv / BLOCK)) + 1
        # the terrain and the rays never change: their warp views are made once
        self._terrain = [wp.from_torch(self._corners), wp.from_torch(self._low), wp.from_torch(self._top)]
        self._wp_rays = wp.from_torch(self._rays)

    def cast(self, pos: torch.Tensor, rot: torch.Tensor) -> torch.Tensor:
        """Depth [N, R] float32 (m) from camera positions [N, 3] and rotations [N, 3, 3] (float64)."""
        pos, rot = pos.contiguous(), rot.contiguous()
        n, r = len(pos), len(self._rays)
        out = torch.empty(n, r, dtype=torch.float32, device=self.device)
        hi = torch.empty(n, dtype=torch.float64, device=self.device)
        with warp_runtime.torch_stream(self.device):
            wp_pos = wp.from_torch(pos)
            wp.launch(raycast_warp.reach_top, dim=n,
                      inputs=[self._terrain[2], wp_pos, self._origin_x, self._origin_y, self._inv, self._w],
                      outputs=[wp.from_torch(hi)])
            wp.launch(raycast_warp.cast_depth, dim=(n, r),
                      inputs=[*self._terrain, self._ny, self._nx, self._origin_x, self._origin_y, self._inv, wp_pos,
                              wp.from_torch(rot), self._wp_rays, wp.from_torch(hi), self.near, self.far],
                      outputs=[wp.from_torch(out)])
        return out

    def process(self, raw: torch.Tensor, uniform: torch.Tensor, normal: torch.Tensor, edge_prob: float,
                edge_threshold: float, drop_prob: float, noise_std: float, blur: bool, delayed: torch.Tensor,
                previous: torch.Tensor) -> torch.Tensor:
        """Processed images [N, H, W] from raw depth [N, H, W] (``depth_image.process_depth``'s arguments);
        ``previous`` [N, H, W] (contiguous float32) is updated in place."""
        raw = raw.contiguous()
        n, rows, cols = raw.shape
        if uniform.numel() == 0:
            uniform = torch.zeros(n, 2, rows, cols, device=self.device)
        if normal.numel() == 0:
            normal = torch.zeros(n, rows, cols, device=self.device)
        noisy, blurred, out = (torch.empty_like(raw) for _ in range(3))
        shape, f32 = (n, rows, cols), wp.float32
        with warp_runtime.torch_stream(self.device):
            wp.launch(depth_image_warp.noisy, dim=shape,
                      inputs=[wp.from_torch(raw), wp.from_torch(uniform.contiguous()),
                              wp.from_torch(normal.contiguous()), f32(edge_prob), f32(edge_threshold),
                              f32(drop_prob), f32(noise_std), f32(self.near), f32(self.far)],
                      outputs=[wp.from_torch(noisy)])
            wp.launch(depth_image_warp.blur_rows, dim=shape, inputs=[wp.from_torch(noisy), int(blur)],
                      outputs=[wp.from_torch(blurred)])
            wp.launch(depth_image_warp.finish, dim=shape,
                      inputs=[wp.from_torch(blurred), int(blur), f32(self.near), f32(self.far),
                              wp.from_torch(delayed.contiguous()), wp.from_torch(previous)],
                      outputs=[wp.from_torch(out)])
        return out
