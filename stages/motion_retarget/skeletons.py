"""Skeleton profiles: which human joint of a BVH file stands for each G1 keypoint.

Built-in profiles (``profiles/lafan1.yaml``, ``profiles/cmu.yaml``) cover the LAFAN1
and CMU namings; a user adds one by writing the same YAML and passing its path.
``keypoints_from_bvh`` turns a parsed BVH into the shared ``KeypointClip`` form,
converting units to metres and the up axis to +z.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from stages.motion_retarget.bvh import BvhClip
from stages.motion_retarget.keypoints import (
    KEYPOINTS,
    KP,
    OPTIONAL_KEYPOINTS,
    REQUIRED_KEYPOINTS,
    KeypointClip,
)

PROFILE_DIR = Path(__file__).parent / "profiles"
"""Where the built-in profile YAMLs live."""
BUILTIN: dict[str, Path] = {"lafan1": PROFILE_DIR / "lafan1.yaml", "cmu": PROFILE_DIR / "cmu.yaml"}
"""Built-in profile name -> YAML file."""

UNIT_SCALE: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu_asf": 0.0254 / 0.45}
"""Length unit -> metres per unit. ``cmu_asf`` is the CMU ASF unit (1/0.45 inch) of the cgspeed BVHs."""
AUTO_UNIT_RANGES: tuple[tuple[str, float, float], ...] = (("m", 0.8, 3.0), ("cmu_asf", 14.0, 53.0),
                                                          ("cm", 80.0, 300.0))
"""For ``units: auto``: unit chosen when the toe-to-head bone path length (file units) is in [lo, hi)."""
UP_AXES = ("auto", "y", "z")
"""Accepted up-axis values."""

# Y-up -> Z-up is +90 deg about x: (x, y, z) -> (x, -z, y); keeps the frame right-handed.
_Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


class SkeletonError(ValueError):
    """An unknown skeleton, a bad profile, or a BVH that lacks the joints a profile names."""


@dataclass(frozen=True)
class SkeletonProfile:
    """G1 keypoint -> candidate human joint names, plus the file conventions."""

    name: str
    """Profile name (``lafan1``, ``cmu`` or the YAML's ``name``)."""
    keypoints: dict[str, tuple[str, ...]]
    """Keypoint -> candidate joint names, first present wins."""
    units: str = "auto"
    """Length unit of the files (a key of ``UNIT_SCALE``, or ``auto``)."""
    up: str = "auto"
    """Up axis of the files: ``y``, ``z`` or ``auto``."""
    path: Path | None = None
    """YAML it was read from."""


def load_profile(spec: str | Path) -> SkeletonProfile:
    """``lafan1``, ``cmu`` or a path to a profile YAML; raises ``SkeletonError`` otherwise."""
    s = str(spec)
    if s in BUILTIN:
        path = BUILTIN[s]
    elif s.endswith((".yaml", ".yml")):
        path = Path(s)
        if not path.is_file():
            raise SkeletonError(f"skeleton profile {s}: file not found")
    else:
        raise SkeletonError(f"unknown skeleton {s!r}: use one of {', '.join(BUILTIN)} or a path to a "
                            f".yaml profile")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise SkeletonError(f"skeleton profile {path}: not valid YAML ({exc})") from None
    if not isinstance(data, dict):
        raise SkeletonError(f"skeleton profile {path}: expected a mapping at the top level")
    unknown = sorted(set(data) - {"name", "units", "up", "keypoints"})
    if unknown:
        raise SkeletonError(f"skeleton profile {path}: {unknown[0]}: unknown key (known: keypoints, name, units, up)")
    units = str(data.get("units", "auto"))
    if units != "auto" and units not in UNIT_SCALE:
        raise SkeletonError(f"skeleton profile {path}: units: expected auto or one of {', '.join(UNIT_SCALE)}, "
                            f"got {units!r}")
    up = str(data.get("up", "auto")).lower()
    if up not in UP_AXES:
        raise SkeletonError(f"skeleton profile {path}: up: expected one of {', '.join(UP_AXES)}, got {up!r}")
    kps = data.get("keypoints")
    if not isinstance(kps, dict):
        raise SkeletonError(f"skeleton profile {path}: keypoints: expected a mapping keypoint -> joint name(s)")
    out: dict[str, tuple[str, ...]] = {}
    for k, v in kps.items():
        if k not in KP:
            raise SkeletonError(f"skeleton profile {path}: keypoints.{k}: unknown keypoint "
                                f"(known: {', '.join(KEYPOINTS)})")
        names = [v] if isinstance(v, str) else v
        if not isinstance(names, list) or not names or not all(isinstance(n, str) and n for n in names):
            raise SkeletonError(f"skeleton profile {path}: keypoints.{k}: expected a joint name or a list of names")
        out[k] = tuple(names)
    missing = [k for k in REQUIRED_KEYPOINTS if k not in out]
    if missing:
        raise SkeletonError(f"skeleton profile {path}: keypoints: missing {', '.join(missing)}")
    return SkeletonProfile(name=str(data.get("name", path.stem)), keypoints=out, units=units, up=up, path=path)


CHAIN_CHILD: dict[str, str] = {
    f"{s}_{a}": f"{s}_{b}" for s in ("left", "right")
    for a, b in (("hip", "knee"), ("knee", "ankle"), ("ankle", "toe"), ("shoulder", "elbow"),
                 ("elbow", "wrist"), ("wrist", "hand"))}
"""Limb keypoint -> the next keypoint down its chain: the hierarchy decides between candidate joints."""


def _depth_above(bvh: BvhClip, ancestor: int, joint: int) -> int | None:
    """Hops from ``joint`` up to ``ancestor`` (None if it is not an ancestor)."""
    hops, i = 0, joint
    while i >= 0:
        if i == ancestor:
            return hops
        i, hops = bvh.parents[i], hops + 1
    return None


def resolve_joints(profile: SkeletonProfile, bvh: BvhClip) -> dict[str, int]:
    """Keypoint -> BVH joint index; raises ``SkeletonError`` listing every required joint the file lacks.

    Leaf keypoints (toes, hands, pelvis, torso, head) take the first candidate present. A limb
    keypoint takes, among its present candidates, the *nearest ancestor* of the joint chosen for
    the next keypoint down the chain. That resolves names that mean different joints in
    different releases from the hierarchy, not from list order: in the CMU 3dsMax-friendly BVHs
    ``LeftShoulder`` is the shoulder (its child is ``LeftElbow``), while in the MotionBuilder-friendly
    ones it is the clavicle above ``LeftArm``, and ``LeftArm`` is the nearer ancestor of the elbow.
    """
    found: dict[str, int] = {}
    missing: list[str] = []
    order = sorted(profile.keypoints, key=lambda k: -_chain_rank(k))  # children before parents
    for k in order:
        cands = profile.keypoints[k]
        present = [bvh.names.index(c) for c in cands if c in bvh.names]
        child = CHAIN_CHILD.get(k)
        if present and child in found:
            hops = [(_depth_above(bvh, j, found[child]), n) for n, j in enumerate(present)]
            above = [(h, n) for h, n in hops if h]
            if not above:
                raise SkeletonError(
                    f"{bvh.path}: skeleton profile {profile.name!r}: {k}: none of the joints "
                    f"{', '.join(bvh.names[j] for j in present)} is above {bvh.names[found[child]]} "
                    f"({child}) in the hierarchy")
            found[k] = present[min(above)[1]]
        elif present:
            found[k] = present[0]
        elif k not in OPTIONAL_KEYPOINTS:
            missing.append(f"{k} ({' | '.join(cands)})")
    if missing:
        missing.sort(key=lambda m: list(profile.keypoints).index(m.split(" ")[0]))  # profile order
        raise SkeletonError(f"{bvh.path}: skeleton profile {profile.name!r} names joints missing from the file: "
                            f"{'; '.join(missing)}. The file has: {', '.join(bvh.names)}")
    return {k: found[k] for k in profile.keypoints if k in found}


def _chain_rank(k: str) -> int:
    """How far down its limb chain a keypoint sits (hip 0 ... toe 3, shoulder 0 ... hand 3)."""
    n = 0
    while k in CHAIN_CHILD.values():
        k = next(p for p, c in CHAIN_CHILD.items() if c == k)
        n += 1
    return n


def infer_units(bvh: BvhClip, joints: dict[str, int], path: Path) -> str:
    """Pick m / cm / cmu_asf from the skeleton's toe-to-head bone path length."""
    length = bvh.chain_length(bvh.names[joints["left_toe"]], bvh.names[joints["head"]])
    for unit, lo, hi in AUTO_UNIT_RANGES:
        if lo <= length < hi:
            return unit
    raise SkeletonError(f"{path}: cannot infer units: toe-to-head bone path is {length:.3g} file units, "
                        f"not a human size in m, cm or cmu_asf; pass units explicitly ({', '.join(UNIT_SCALE)})")


def infer_up(positions: np.ndarray, joints: dict[str, int], path: Path) -> str:
    """Pick y or z as up from where the head sits relative to the ankles ([T, J, 3] file axes)."""
    mid_ankle = 0.5 * (positions[:, joints["left_ankle"]] + positions[:, joints["right_ankle"]])
    v = np.median(positions[:, joints["head"]] - mid_ankle, axis=0)
    axis = int(np.argmax(np.abs(v)))
    if axis == 0 or v[axis] <= 0:
        raise SkeletonError(f"{path}: cannot infer the up axis (head - ankles = {np.round(v, 3).tolist()} "
                            f"in file axes); pass up explicitly (y or z)")
    return "yz"[axis - 1]


def keypoints_from_bvh(bvh: BvhClip, profile: SkeletonProfile, *, units: str = "auto", up: str = "auto",
                       name: str | None = None) -> KeypointClip:
    """Map a parsed BVH onto the keypoint form: metres, z up; ``units``/``up`` override the profile's."""
    joints = resolve_joints(profile, bvh)
    unit = units if units != "auto" else profile.units
    if unit == "auto":
        unit = infer_units(bvh, joints, bvh.path)
    if unit not in UNIT_SCALE:
        raise SkeletonError(f"units: expected auto or one of {', '.join(UNIT_SCALE)}, got {unit!r}")
    axis = up.lower() if up != "auto" else profile.up
    if axis == "auto":
        axis = infer_up(bvh.positions, joints, bvh.path)
    if axis not in ("y", "z"):
        raise SkeletonError(f"up: expected auto, y or z, got {axis!r}")
    p = bvh.positions * UNIT_SCALE[unit]
    if axis == "y":
        p = p @ _Y_UP_TO_Z_UP.T
    T = p.shape[0]
    out = np.full((T, len(KEYPOINTS), 3), np.nan)
    present = np.zeros(len(KEYPOINTS), dtype=bool)
    for k, j in joints.items():
        out[:, KP[k]] = p[:, j]
        present[KP[k]] = True
    return KeypointClip(name=name or bvh.path.stem, kind="bvh", source=str(bvh.path), fps=bvh.fps,
                        positions=out, present=present)
