"""Warp's process-wide setup (the ``[gpu]`` extra): the kernel cache location, then ``wp.init``.

Kernel compilation is the slow part of a first warp run (~40 s for MuJoCo-Warp on 2 cores), so the
cache goes where it is chosen, not wherever warp defaults: ``WARP_CACHE_PATH`` when set (``make test``
points it into the venv, so a fresh clone compiles once and every later run reuses it), else the user
cache ``$XDG_CACHE_HOME/parkourformer/warp`` (``~/.cache/...``).
"""

from __future__ import annotations

import os
from pathlib import Path

import warp as wp


def cache_dir() -> Path:
    """Where compiled warp kernels are kept."""
    if "WARP_CACHE_PATH" in os.environ:
        return Path(os.environ["WARP_CACHE_PATH"])
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "parkourformer" / "warp"


def init() -> None:
    """Point warp at ``cache_dir()`` and initialise it (a no-op after the first call)."""
    if wp.config.kernel_cache_dir is None:
        wp.config.kernel_cache_dir = str(cache_dir())
    wp.config.quiet = True
    wp.init()


_STREAMS: dict[int, object] = {}


def warp_stream(device):
    """Torch's current CUDA stream of ``device`` as a warp stream (one wrapper per stream, reused)."""
    import torch

    ts = torch.cuda.current_stream(torch.device(device))
    if ts.cuda_stream not in _STREAMS:
        _STREAMS[ts.cuda_stream] = wp.stream_from_torch(ts)
    return _STREAMS[ts.cuda_stream]


def torch_stream(device):
    """Context that queues warp launches on torch's current stream of ``device`` (CUDA), so they run after
    the torch ops before them and before those after, with no host sync; on the CPU device, the CPU."""
    import torch

    if torch.device(device).type == "cuda":
        return wp.ScopedStream(warp_stream(device))
    return wp.ScopedDevice("cpu")
