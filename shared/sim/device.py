"""Which device a process computes on: under torchrun each rank takes ``cuda:LOCAL_RANK``, for torch and
warp alike (warp's device names are torch's: ``cuda:<i>``, ``cpu``)."""

from __future__ import annotations

import os

import torch


def resolve_device(configured: str, environ: dict[str, str] | None = None) -> torch.device:
    """The torch device of this process: ``cuda:LOCAL_RANK`` when ``configured`` is CUDA (or torchrun
    started several ranks), else ``configured`` as given."""
    env = os.environ if environ is None else environ
    world = int(env.get("WORLD_SIZE", "1"))
    dev = torch.device(configured)
    if world > 1 or dev.type == "cuda":
        if "LOCAL_RANK" in env:
            return torch.device("cuda", int(env["LOCAL_RANK"]))
        return torch.device("cuda", dev.index or 0) if dev.type == "cuda" else torch.device("cuda", 0)
    return dev


def warp_device_name(device: torch.device | str) -> str:
    """Warp's name of a torch device: ``cuda:<i>`` (index 0 when unset) or ``cpu``."""
    dev = torch.device(device)
    return f"cuda:{dev.index or 0}" if dev.type == "cuda" else "cpu"
