"""The intermediate form every source produces: named keypoint trajectories on a ground.

Both BVH files and the procedural gait model end up here, and the retargeter only
reads this form. World frame: z up, metres. Keypoints are the human joint
centres the G1 can be matched to (``KEYPOINTS``); orientations are optional and,
where given, are target orientations of the matching G1 body in the G1's own
convention (identity = the body's orientation at the URDF zero pose, standing
upright facing +x). Sources that only know positions leave them out, and the
retargeter derives pelvis, torso and foot orientations from the positions
(``frames.derive_orientations``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SIDES = ("left", "right")
"""Limb side prefixes, in that order everywhere."""

KEYPOINTS: tuple[str, ...] = (
    "pelvis",
    "left_hip", "left_knee", "left_ankle", "left_toe",
    "right_hip", "right_knee", "right_ankle", "right_toe",
    "torso", "head",
    "left_shoulder", "left_elbow", "left_wrist", "left_hand",
    "right_shoulder", "right_elbow", "right_wrist", "right_hand",
)
"""Every keypoint name, in the order of the ``K`` axis of ``KeypointClip.positions``."""
KP: dict[str, int] = {n: i for i, n in enumerate(KEYPOINTS)}
"""Keypoint name -> index on the K axis."""

OPTIONAL_KEYPOINTS: frozenset[str] = frozenset({"left_hand", "right_hand"})
"""Keypoints a source may omit (hand tips: many skeletons end at the wrist)."""
REQUIRED_KEYPOINTS: tuple[str, ...] = tuple(k for k in KEYPOINTS if k not in OPTIONAL_KEYPOINTS)
"""Keypoints every source must provide."""

ORIENTED_KEYPOINTS: tuple[str, ...] = ("pelvis", "torso", "left_ankle", "right_ankle", "left_wrist", "right_wrist")
"""Keypoints that may carry an orientation target (pelvis, torso, feet, hands)."""

SEGMENTS: tuple[tuple[str, str], ...] = (
    ("pelvis", "left_hip"), ("left_hip", "left_knee"), ("left_knee", "left_ankle"), ("left_ankle", "left_toe"),
    ("pelvis", "right_hip"), ("right_hip", "right_knee"), ("right_knee", "right_ankle"),
    ("right_ankle", "right_toe"),
    ("pelvis", "torso"), ("torso", "head"),
    ("torso", "left_shoulder"), ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("left_wrist", "left_hand"),
    ("torso", "right_shoulder"), ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
    ("right_wrist", "right_hand"),
)
"""(parent, child) limb segments, parents before children: the tree that per-limb scaling rebuilds."""


@dataclass(frozen=True)
class Box:
    """An axis-aligned block of terrain: inside [x0, x1] x [y0, y1] the ground is at ``top``."""

    x0: float
    """Lower x bound (m)."""
    x1: float
    """Upper x bound (m)."""
    y0: float
    """Lower y bound (m)."""
    y1: float
    """Upper y bound (m)."""
    top: float
    """Ground height inside (m); negative for a pit (a gap)."""


@dataclass(frozen=True)
class Ground:
    """Piecewise-flat terrain: a base height and boxes; a later box overrides an earlier one."""

    base: float = 0.0
    """Ground height outside every box (m)."""
    boxes: tuple[Box, ...] = ()
    """Steps, platforms and pits, in painting order."""

    def height_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Ground height under world points (any matching shapes)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        h = np.full(np.broadcast(x, y).shape, self.base)
        for b in self.boxes:
            inside = (x >= b.x0) & (x < b.x1) & (y >= b.y0) & (y < b.y1)
            h = np.where(inside, b.top, h)
        return h

    def max_under(self, x: np.ndarray, y: np.ndarray, heading: np.ndarray, back: float, front: float,
                  half_width: float, n: int = 5) -> np.ndarray:
        """Highest ground under a foot-shaped rectangle per point ([...] arrays), heading in rad."""
        c, s = np.cos(heading)[..., None], np.sin(heading)[..., None]
        along = np.linspace(-back, front, n)
        best = None
        for lat in (-half_width, 0.0, half_width):
            px = x[..., None] + c * along - s * lat
            py = y[..., None] + s * along + c * lat
            h = self.height_at(px, py).max(axis=-1)
            best = h if best is None else np.maximum(best, h)
        return best

    def scaled(self, k: float) -> Ground:
        """The same terrain with every length multiplied by ``k`` (used with per-limb scaling)."""
        return Ground(self.base * k, tuple(Box(b.x0 * k, b.x1 * k, b.y0 * k, b.y1 * k, b.top * k)
                                           for b in self.boxes))

    def shifted(self, dz: float) -> Ground:
        """The same terrain raised by ``dz``."""
        return Ground(self.base + dz, tuple(Box(b.x0, b.x1, b.y0, b.y1, b.top + dz) for b in self.boxes))

    def describe(self) -> dict:
        """JSON-safe description for artifact metadata."""
        return {"base": self.base, "boxes": [[b.x0, b.x1, b.y0, b.y1, b.top] for b in self.boxes]}


@dataclass
class KeypointClip:
    """One motion as keypoint trajectories: the form both sources produce and the retargeter reads."""

    name: str
    """Clip id, unique within a run (e.g. ``walk_1.0`` or ``<bvh stem>``)."""
    kind: str
    """Motion type (procedural kind, or ``bvh``)."""
    source: str
    """Where it came from: a BVH path, or ``procedural:<kind>``."""
    fps: float
    """Sample rate of ``positions`` (Hz)."""
    positions: np.ndarray
    """[T, K, 3] world positions (m, z up) in ``KEYPOINTS`` order; NaN rows for absent keypoints."""
    present: np.ndarray
    """[K] bool: which keypoints the source provides."""
    rotations: dict[str, np.ndarray] = field(default_factory=dict)
    """Keypoint name -> [T, 3, 3] target orientation of the matching G1 body (optional)."""
    ground: Ground | None = None
    """Terrain under the motion; None means flat ground, estimated from the lowest foot samples."""
    foot_rest_height: dict[str, float] | None = None
    """Height above the ground of the ankle and toe keypoints with the foot flat ({"ankle": h, "toe": h});
    None means estimate it from the clip."""

    def __post_init__(self) -> None:
        p = np.asarray(self.positions, dtype=np.float64)
        if p.ndim != 3 or p.shape[1:] != (len(KEYPOINTS), 3):
            raise ValueError(f"{self.source}: positions: expected [T, {len(KEYPOINTS)}, 3], got {p.shape}")
        if p.shape[0] < 2:
            raise ValueError(f"{self.source}: zero-length clip ({p.shape[0]} frame(s)); need at least 2")
        if not self.fps > 0:
            raise ValueError(f"{self.source}: fps must be > 0, got {self.fps}")
        self.present = np.asarray(self.present, dtype=bool)
        missing = [k for k in REQUIRED_KEYPOINTS if not self.present[KP[k]]]
        if missing:
            raise ValueError(f"{self.source}: required keypoints missing: {', '.join(missing)}")
        bad = ~np.isfinite(p[:, self.present])
        if bad.any():
            t, k, _ = np.argwhere(bad)[0]
            kname = np.array(KEYPOINTS)[self.present][k]
            raise ValueError(f"{self.source}: non-finite position of keypoint {kname!r} at frame {t}")
        for k, r in self.rotations.items():
            if k not in ORIENTED_KEYPOINTS:
                raise ValueError(f"{self.source}: rotations: {k!r} cannot carry an orientation "
                                 f"(allowed: {', '.join(ORIENTED_KEYPOINTS)})")
            if np.shape(r) != (p.shape[0], 3, 3):
                raise ValueError(f"{self.source}: rotations[{k!r}]: expected [{p.shape[0]}, 3, 3], "
                                 f"got {np.shape(r)}")
        self.positions = p

    @property
    def num_frames(self) -> int:
        """T."""
        return int(self.positions.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last sample."""
        return (self.num_frames - 1) / self.fps

    def pos(self, name: str) -> np.ndarray:
        """[T, 3] trajectory of one keypoint."""
        return self.positions[:, KP[name]]
