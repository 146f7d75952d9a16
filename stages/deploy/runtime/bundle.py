"""Load a verified bundle: ``bundle.yaml`` into arrays in policy order, each joint mapped to its motor by name."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .g1_motors import SDK_INDEX
from .manifest import BundleError, verify_manifest

BUNDLE_YAML = "bundle.yaml"
SIM2SIM = "sim2sim.json"
FORMAT = 1
JOINT_FIELDS = ("kp", "kd", "default_pos", "action_scale", "effort_limit", "lower", "upper")
"""Per-joint numbers every bundle joint entry carries."""


@dataclass(frozen=True)
class DepthSpec:
    """The training depth pipeline (FACTS §3), as the runtime must reproduce it."""

    width: int
    height: int
    fov_x_deg: float
    fov_y_deg: float
    crop_top: int
    crop_bottom: int
    crop_left: int
    crop_right: int
    blur: bool
    blur_sigma: float
    near: float
    far: float
    update_every: int

    @property
    def out_shape(self) -> tuple[int, int]:
        """(rows, cols) after cropping."""
        return (self.height - self.crop_top - self.crop_bottom, self.width - self.crop_left - self.crop_right)


@dataclass(frozen=True)
class Bundle:
    """A verified bundle; every [J] array is in policy order, ``sdk_index`` [J] maps it to motor slots."""

    root: Path
    doc: dict
    joint_names: tuple[str, ...]
    sdk_index: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    default_pos: np.ndarray
    action_scale: np.ndarray
    effort_limit: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    action_clip: float
    obs_terms: tuple[tuple[str, int, float], ...]
    history: int
    command_low: np.ndarray
    command_high: np.ndarray
    control_dt: float
    depth: DepthSpec | None
    policy_path: Path
    input_names: tuple[str, ...]
    sim2sim: dict | None = field(default=None)
    gait_period: float | None = field(default=None)
    """Gait clock period (s) when the policy observes the gait phase (``observation.gait_clock``)."""
    gait_offsets: np.ndarray | None = field(default=None)
    """[K, J] reference cycle the target follows (``observation.gait_clock.reference``), policy joint order."""
    gait_speed: float = 0.0
    """The reference cycle's speed (m/s): amplitude 1 at this commanded speed."""
    stand_threshold: float = 0.0
    """Commands at or below this norm get amplitude ``stand_amplitude`` (the reference's stand threshold)."""
    stand_amplitude: float = 0.0
    """The reference's least amplitude (0 stands on the default pose, > 0 steps in place)."""

    @property
    def obs_dim(self) -> int:
        """Width of one observation frame."""
        return sum(w for _, w, _ in self.obs_terms)


def _get(doc: dict, dotted: str, kind: type | tuple[type, ...] = object) -> Any:
    cur: Any = doc
    for part in dotted.split("."):
        if not isinstance(cur, dict) or part not in cur:
            raise BundleError(f"{BUNDLE_YAML}: {dotted}: missing")
        cur = cur[part]
    if not isinstance(cur, kind) or isinstance(cur, bool) and kind in ((int, float), int, float):
        raise BundleError(f"{BUNDLE_YAML}: {dotted}: expected {kind}, got {cur!r}")
    return cur


def _finite(x: float, where: str) -> float:
    if not math.isfinite(x):
        raise BundleError(f"{BUNDLE_YAML}: {where}: not finite ({x})")
    return float(x)


def parse_joints(entries: list) -> tuple[tuple[str, ...], np.ndarray, dict[str, np.ndarray]]:
    """(names, sdk_index [J], field -> [J]) from the ``joints`` list; errors name the joint."""
    names, index, cols = [], [], {k: [] for k in JOINT_FIELDS}
    for i, e in enumerate(entries):
        if not isinstance(e, dict) or not isinstance(e.get("name"), str):
            raise BundleError(f"{BUNDLE_YAML}: joints[{i}]: expected a mapping with a name")
        name = e["name"]
        if name not in SDK_INDEX:
            raise BundleError(f"{BUNDLE_YAML}: joints[{i}] {name!r}: not a G1 joint")
        if name in names:
            raise BundleError(f"{BUNDLE_YAML}: joints[{i}] {name!r}: listed twice")
        if e.get("sdk_index") != SDK_INDEX[name]:
            raise BundleError(f"{BUNDLE_YAML}: joint {name!r}: sdk_index {e.get('sdk_index')!r} but the G1 drives it "
                              f"on motor {SDK_INDEX[name]}")
        for k in JOINT_FIELDS:
            v = e.get(k)
            if not isinstance(v, (int, float)) or isinstance(v, bool):
                raise BundleError(f"{BUNDLE_YAML}: joint {name!r}: {k}: expected a number, got {v!r}")
            cols[k].append(_finite(v, f"joint {name!r}: {k}"))
        names.append(name)
        index.append(SDK_INDEX[name])
    if not names:
        raise BundleError(f"{BUNDLE_YAML}: joints: empty")
    return tuple(names), np.array(index), {k: np.array(v) for k, v in cols.items()}


def _gait_reference(doc: dict, joints: int, period: float) -> tuple[np.ndarray, float, float, float]:
    """(offsets [K, J], speed, stand threshold, stand amplitude) of ``observation.gait_clock.reference``, checked."""
    where = "observation.gait_clock.reference"
    ref = _get(doc, where, dict)
    try:
        offsets = np.asarray(ref["offsets"], dtype=float)
        speed, stand = float(ref["speed"]), float(ref["stand_threshold"])
        floor = float(ref.get("stand_amplitude", 0.0))  # bundles written before the field stood still
    except (KeyError, TypeError, ValueError) as exc:
        raise BundleError(f"{BUNDLE_YAML}: {where}: expected offsets, speed, stand_threshold ({exc})") from None
    if not (math.isfinite(floor) and 0.0 <= floor <= 1.0):
        raise BundleError(f"{BUNDLE_YAML}: {where}.stand_amplitude: must be in [0, 1], got {floor}")
    steps = period / float(_get(doc, "control.dt", (int, float)))
    if offsets.ndim != 2 or offsets.shape[1] != joints or abs(offsets.shape[0] - steps) > 1e-6:
        raise BundleError(f"{BUNDLE_YAML}: {where}.offsets: expected [{steps:g}, {joints}], got {list(offsets.shape)}")
    if not (np.isfinite(offsets).all() and math.isfinite(speed) and speed > 0 and math.isfinite(stand)):
        raise BundleError(f"{BUNDLE_YAML}: {where}: offsets and stand_threshold must be finite and speed > 0")
    return offsets, speed, stand, floor


def load_bundle(root: str | Path, verify: bool = True) -> Bundle:
    """Verify ``root`` against its manifest, then parse it; BundleError names what is wrong."""
    root = Path(root)
    if verify:
        verify_manifest(root)
    try:
        doc = yaml.safe_load((root / BUNDLE_YAML).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise BundleError(f"{root / BUNDLE_YAML}: unreadable ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise BundleError(f"{root / BUNDLE_YAML}: format: expected {FORMAT}")
    names, sdk_index, cols = parse_joints(_get(doc, "joints", list))
    bad = [n for n, lo, hi in zip(names, cols["lower"], cols["upper"], strict=True) if not lo < hi]
    if bad:
        raise BundleError(f"{BUNDLE_YAML}: joint {bad[0]!r}: lower limit is not below upper")
    terms = []
    for i, t in enumerate(_get(doc, "observation.terms", list)):
        try:
            terms.append((str(t["name"]), int(t["width"]), _finite(float(t["scale"]), f"observation.terms[{i}]")))
        except (KeyError, TypeError, ValueError):
            raise BundleError(f"{BUNDLE_YAML}: observation.terms[{i}]: expected name, width, scale") from None
    env = _get(doc, "command", dict)
    try:
        low = np.array([env[k][0] for k in ("vx", "vy", "yaw_rate")], dtype=float)
        high = np.array([env[k][1] for k in ("vx", "vy", "yaw_rate")], dtype=float)
    except (KeyError, TypeError, IndexError):
        raise BundleError(f"{BUNDLE_YAML}: command: expected vx, vy, yaw_rate as [min, max]") from None
    if not (np.isfinite(low).all() and np.isfinite(high).all() and (low <= high).all()):
        raise BundleError(f"{BUNDLE_YAML}: command: each range needs finite min <= max")
    depth = None
    d = _get(doc, "depth", dict)
    if d.get("enabled"):
        c, b = _get(doc, "depth.crop", dict), _get(doc, "depth.blur", dict)
        try:
            depth = DepthSpec(int(d["width"]), int(d["height"]), float(d["fov_x_deg"]), float(d["fov_y_deg"]),
                              int(c["top"]), int(c["bottom"]), int(c["left"]), int(c["right"]), bool(b["enabled"]),
                              float(b["sigma"]), float(d["near"]), float(d["far"]), int(d["update_every"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise BundleError(f"{BUNDLE_YAML}: depth: {exc}") from None
    gait_period, gait_offsets, gait_speed, stand_threshold, stand_amplitude = None, None, 0.0, 0.0, 0.0
    if "gait_clock" in _get(doc, "observation", dict):
        gait_period = _finite(float(_get(doc, "observation.gait_clock.period_s", (int, float))),
                              "observation.gait_clock.period_s")
        if gait_period <= 0:
            raise BundleError(f"{BUNDLE_YAML}: observation.gait_clock.period_s: must be > 0, got {gait_period}")
        if "reference" in doc["observation"]["gait_clock"]:
            gait_offsets, gait_speed, stand_threshold, stand_amplitude = _gait_reference(doc, len(names), gait_period)
    policy = root / _get(doc, "policy.file", str)
    if not policy.is_file():
        raise BundleError(f"{policy}: missing")
    sim2sim = None
    if (root / SIM2SIM).is_file():
        sim2sim = json.loads((root / SIM2SIM).read_text())
    return Bundle(
        root=root, doc=doc, joint_names=names, sdk_index=sdk_index, kp=cols["kp"], kd=cols["kd"],
        default_pos=cols["default_pos"], action_scale=cols["action_scale"], effort_limit=cols["effort_limit"],
        lower=cols["lower"], upper=cols["upper"], action_clip=_finite(float(_get(doc, "action.clip", (int, float))),
                                                                      "action.clip"),
        obs_terms=tuple(terms), history=int(_get(doc, "observation.history.frames", int)),
        command_low=low, command_high=high, control_dt=float(_get(doc, "control.dt", (int, float))),
        depth=depth, policy_path=policy, input_names=tuple(_get(doc, "policy.inputs", dict)), sim2sim=sim2sim,
        gait_period=gait_period, gait_offsets=gait_offsets, gait_speed=gait_speed, stand_threshold=stand_threshold,
        stand_amplitude=stand_amplitude)
