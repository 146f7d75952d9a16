"""Depth-noise settings of an evaluation sweep, as overrides of shared/sim's ``DepthNoiseConfig``.

One depth pipeline: every setting is a ``DepthNoiseConfig`` of the camera training uses
(shared/sim/depth.py). A setting is named ``clean``, ``train`` (the training config's own noise)
or ``<corruption>:<strength>``, which switches that corruption on alone at that strength:

| corruption | strength | config |
|---|---|---|
| gaussian | std (m) | gaussian_std |
| dropout | hole probability per pixel | dropout_prob |
| edge | probability at a depth edge (stereo shadow) | edge_prob |
| latency | delay (ms), rounded to 20 ms frames | latency_frames, latency_prob 1 |
| frozen | probability per step of no new frame | frozen_prob |
| blur | extra Gaussian blur sigma (px) | extra_blur_sigma |
| pose | multiple of +-1 cm / +-3 deg camera pose error | pose_jitter_pos, pose_jitter_rot |
| stereo | range-dependent std coefficient (1/m) | range_noise |
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from shared.g1 import CONTROL_DT

_ALL_OFF = {"gaussian": False, "dropout": False, "edge_artifacts": False, "latency": False, "pose_jitter": False,
            "frozen_prob": 0.0, "extra_blur_sigma": 0.0, "range_noise": 0.0, "latency_frames": 1, "level": 1.0}
"""Every model off (strength fields of the always-on switches at their defaults)."""

CORRUPTIONS = ("gaussian", "dropout", "edge", "latency", "frozen", "blur", "pose", "stereo")
"""Corruptions a sweep can strengthen one at a time."""


def _overrides(corruption: str, s: float) -> dict[str, Any]:
    if corruption == "gaussian":
        return {"gaussian": True, "gaussian_std": s}
    if corruption == "dropout":
        return {"dropout": True, "dropout_prob": min(s, 1.0)}
    if corruption == "edge":
        return {"edge_artifacts": True, "edge_prob": min(s, 1.0)}
    if corruption == "latency":
        frames = round(s / 1000.0 / CONTROL_DT)
        return {"latency": frames > 0, "latency_prob": 1.0, "latency_frames": max(frames, 1)}
    if corruption == "frozen":
        return {"frozen_prob": min(s, 1.0)}
    if corruption == "blur":
        return {"extra_blur_sigma": s}
    if corruption == "pose":
        return {"pose_jitter": True, "pose_jitter_pos": 0.01 * s, "pose_jitter_rot": math.radians(3.0) * s}
    if corruption == "stereo":
        return {"range_noise": s}
    raise ValueError(f"unknown corruption {corruption!r} (known: {list(CORRUPTIONS)})")


@dataclass(frozen=True)
class NoiseSetting:
    """One point of the sweep: its name, corruption, strength and the DepthNoiseConfig fields it sets."""

    name: str
    corruption: str
    """``clean``, ``train`` or one of CORRUPTIONS."""
    strength: float
    """The corruption's strength (0 for clean, 1 for train)."""
    overrides: dict[str, Any]
    """DepthNoiseConfig fields (applied over the training env's noise config)."""


def parse_setting(name: str) -> NoiseSetting:
    """``clean`` | ``train`` | ``<corruption>:<strength>`` -> NoiseSetting; a bad name raises naming it."""
    name = name.strip()
    if name == "clean":
        return NoiseSetting("clean", "clean", 0.0, {"level": 0.0})
    if name == "train":
        return NoiseSetting("train", "train", 1.0, {})
    corruption, sep, value = name.partition(":")
    if not sep:
        raise ValueError(f"noise setting {name!r}: expected clean, train or <corruption>:<strength> "
                         f"(corruptions: {list(CORRUPTIONS)})")
    try:
        s = float(value)
    except ValueError:
        raise ValueError(f"noise setting {name!r}: strength {value!r} is not a number") from None
    if not math.isfinite(s) or s < 0:
        raise ValueError(f"noise setting {name!r}: strength must be finite and >= 0, got {s}")
    try:
        overrides = _overrides(corruption, s)
    except ValueError as exc:
        raise ValueError(f"noise setting {name!r}: {exc}") from None
    return NoiseSetting(f"{corruption}:{value}", corruption, s, _ALL_OFF | overrides)
