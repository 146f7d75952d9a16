"""Checkpoint files: every stage loads them through ``load_checkpoint`` (``weights_only=True``: tensors
and plain containers only, nothing unpickled), with one clear error for a file that is not one."""

from __future__ import annotations

from pathlib import Path

import torch


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """The checkpoint dict at ``path``; ValueError naming the file if it is truncated, needs unpickling
    or is not a dict."""
    try:
        loaded = torch.load(path, weights_only=True, map_location=map_location)
    except Exception as exc:  # a truncated file or a checkpoint that needs unpickling
        raise ValueError(f"{path}: not a loadable checkpoint ({type(exc).__name__}: {exc})") from None
    if not isinstance(loaded, dict):
        raise ValueError(f"{path}: not a checkpoint (a {type(loaded).__name__}, not a dict)")
    return loaded
