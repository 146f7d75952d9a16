"""Typed params of the motion_retarget stage (validated on load by shared.config.build)."""

from __future__ import annotations

from dataclasses import dataclass, field

from shared.config import require
from stages.motion_retarget.procedural import KINDS
from stages.motion_retarget.skeletons import BUILTIN, UNIT_SCALE

POSITION_GROUPS = ("pelvis", "hip", "knee", "ankle", "toe", "torso", "head", "shoulder", "elbow", "wrist", "hand")
"""Keypoint groups that take a position weight (left/right share one)."""
ORIENTATION_GROUPS = ("pelvis", "torso", "foot", "hand")
"""Bodies that take an orientation weight (foot = ankle keypoint, hand = wrist keypoint)."""
DEFAULT_POSITION_WEIGHTS: dict[str, float] = {
    "pelvis": 1.0, "hip": 0.3, "knee": 0.6, "ankle": 1.5, "toe": 0.2, "torso": 0.6, "head": 0.2,
    "shoulder": 0.5, "elbow": 0.7, "wrist": 1.0, "hand": 0.2}
"""Position weight per group (1/m); a config overrides some and keeps the rest."""
DEFAULT_ORIENTATION_WEIGHTS: dict[str, float] = {"pelvis": 0.5, "torso": 0.5, "foot": 0.6, "hand": 0.3}
"""Orientation weight per body (1/rad)."""


@dataclass
class ProceduralConfig:
    """Which built-in motions to generate, at human scale (see procedural.py)."""

    kinds: tuple[str, ...] = KINDS
    """Motion types to generate (subset of stand, walk, walk_turn, jog, stairs_up, stairs_down, box, gap)."""
    duration_s: float = 8.0
    """Length of the open-ended clips: stand, walk, walk_turn, jog (s)."""
    walk_speeds: tuple[float, ...] = (0.6, 1.0, 1.4)
    """Straight walking speeds (human m/s; the G1 walks about 0.73x as fast)."""
    turn_speed: float = 0.9
    """Walking speed of the turning clips (m/s)."""
    turn_rates: tuple[float, ...] = (0.5, -0.5)
    """Yaw rates of the turning clips (rad/s, + = left)."""
    jog_speeds: tuple[float, ...] = (2.0,)
    """Jogging speeds (human m/s)."""
    stair_count: int = 6
    """Steps per staircase."""
    stair_rise: float = 0.15
    """Step height (m, human scale)."""
    stair_tread: float = 0.32
    """Step depth (m)."""
    box_height: float = 0.3
    """Box height (m)."""
    box_depth: float = 1.0
    """Box depth along the walk (m)."""
    gap_width: float = 0.5
    """Gap width (m)."""
    gap_depth: float = 0.5
    """Gap depth (m)."""
    fps: float = 100.0
    """Generation rate (Hz); the stage resamples to ``fps`` of the stage."""

    def __post_init__(self) -> None:
        for i, k in enumerate(self.kinds):
            require(k in KINDS, f"kinds[{i}]", f"unknown motion {k!r} (known: {', '.join(KINDS)})")
        require(self.duration_s >= 2.0, "duration_s", "must be >= 2 s")
        for name in ("walk_speeds", "jog_speeds"):
            for i, v in enumerate(getattr(self, name)):
                require(0.1 <= v <= (1.8 if name == "walk_speeds" else 3.5), f"{name}[{i}]",
                        f"{v} m/s is outside the range the gait model covers")
        require(0.3 <= self.turn_speed <= 1.5, "turn_speed", "must be in [0.3, 1.5] m/s")
        for i, v in enumerate(self.turn_rates):
            require(0 < abs(v) <= 1.0, f"turn_rates[{i}]", "must be non-zero and within +-1 rad/s")
        require(1 <= self.stair_count <= 20, "stair_count", "must be in 1..20")
        require(0.02 <= self.stair_rise <= 0.25, "stair_rise", "must be in [0.02, 0.25] m")
        require(0.27 <= self.stair_tread <= 0.6, "stair_tread", "must be in [0.27, 0.6] m (a footprint is 0.26 m)")
        require(0.02 <= self.box_height <= 0.45, "box_height", "must be in [0.02, 0.45] m")
        require(0.6 <= self.box_depth <= 3.0, "box_depth", "must be in [0.6, 3.0] m")
        require(0.05 <= self.gap_width <= 0.6, "gap_width", "must be in [0.05, 0.6] m (one stride)")
        require(self.gap_depth > 0, "gap_depth", "must be > 0")
        require(self.fps >= 30, "fps", "must be >= 30 Hz")


@dataclass
class IkConfig:
    """Task weights and solver settings of the per-frame IK."""

    position_weights: dict[str, float] = field(default_factory=dict)
    """Weight per keypoint group (1/m) over ``DEFAULT_POSITION_WEIGHTS``; 0 disables the task."""
    orientation_weights: dict[str, float] = field(default_factory=dict)
    """Weight per oriented body (1/rad) over ``DEFAULT_ORIENTATION_WEIGHTS``; used where the source gives
    or implies that orientation."""
    stance_gain: float = 3.0
    """Multiplier on the ankle position and foot orientation weights of a foot in contact."""
    swing_foot_yaw: float = 0.0
    """Factor on the world-yaw part of a swinging foot's orientation task (its pitch and roll keep the
    full weight): the heading of a pitched foot, derived from ankle -> toe, is ill-defined."""
    damping: float = 1e-4
    """Levenberg-Marquardt damping (its floor; rejected steps raise it)."""
    posture_weight: float = 0.005
    """Pull toward the default pose (resolves redundant joints, e.g. wrist roll without a hand target)."""
    max_iters: int = 8
    """Iterations per frame (warm-started)."""
    first_frame_iters: int = 200
    """Iterations of the first frame."""
    tol: float = 1e-3
    """Step size (rad or m) below which a frame has converged."""

    def __post_init__(self) -> None:
        for name, groups in (("position_weights", POSITION_GROUPS), ("orientation_weights", ORIENTATION_GROUPS)):
            for k, v in getattr(self, name).items():
                require(k in groups, f"{name}.{k}", f"unknown group (known: {', '.join(groups)})")
                require(v >= 0, f"{name}.{k}", "must be >= 0")
        self.position_weights = {**DEFAULT_POSITION_WEIGHTS, **self.position_weights}
        self.orientation_weights = {**DEFAULT_ORIENTATION_WEIGHTS, **self.orientation_weights}
        require(self.stance_gain >= 1, "stance_gain", "must be >= 1")
        require(0 <= self.swing_foot_yaw <= 1, "swing_foot_yaw", "must be in [0, 1]")
        require(self.damping > 0, "damping", "must be > 0")
        require(self.posture_weight >= 0, "posture_weight", "must be >= 0")
        require(self.max_iters >= 1, "max_iters", "must be >= 1")
        require(self.first_frame_iters >= 1, "first_frame_iters", "must be >= 1")
        require(self.tol > 0, "tol", "must be > 0")


@dataclass
class ContactConfig:
    """Foot contact detection on the human keypoints."""

    height_m: float = 0.04
    """Ankle and toe within this height of their flat-foot height above the terrain."""
    speed_mps: float = 0.35
    """Ankle and toe slower than this (m/s)."""
    min_duration_s: float = 0.06
    """Shorter contacts are dropped, shorter gaps filled."""

    def __post_init__(self) -> None:
        require(self.height_m > 0, "height_m", "must be > 0")
        require(self.speed_mps > 0, "speed_mps", "must be > 0")
        require(self.min_duration_s >= 0, "min_duration_s", "must be >= 0")


@dataclass
class QualityConfig:
    """Thresholds above which a clip is dropped (reported in quality.parquet and the log)."""

    max_residual_m: float = 0.15
    """Largest keypoint position residual over the clip."""
    mean_residual_m: float = 0.04
    """Mean keypoint position residual over keypoints and frames."""
    max_unconverged_frac: float = 0.05
    """Share of frames whose IK did not converge."""
    max_limit_excess_rad: float = 0.05
    """Largest joint-limit excess after smoothing (before the final clip to the limits)."""
    max_foot_skate_m: float = 0.03
    """Largest horizontal drift of a G1 sole during one contact."""
    max_penetration_m: float = 0.005
    """Deepest foot sphere below the terrain (after the final lift, so a guard)."""
    max_ground_lift_m: float = 0.05
    """Largest lift the final step needed to get the feet out of the terrain (a floating robot)."""
    min_duration_s: float = 1.0
    """Shortest clip kept."""

    def __post_init__(self) -> None:
        for f in ("max_residual_m", "mean_residual_m", "max_limit_excess_rad", "max_foot_skate_m",
                  "max_penetration_m", "max_ground_lift_m"):
            require(getattr(self, f) > 0, f, "must be > 0")
        require(0 <= self.max_unconverged_frac <= 1, "max_unconverged_frac", "must be in [0, 1]")
        require(self.min_duration_s >= 0, "min_duration_s", "must be >= 0")


@dataclass
class RetargetConfig:
    """Params of the motion_retarget stage."""

    bvh: tuple[str, ...] = ()
    """BVH files or folders (searched recursively), relative to the repository root."""
    skeleton: str = "lafan1"
    """Skeleton profile of the BVH files: lafan1, cmu or a path to a profile YAML."""
    units: str = "auto"
    """Length unit of the BVH files (auto, m, cm, mm, inch, cmu_asf); auto defers to the profile."""
    up: str = "auto"
    """Up axis of the BVH files (auto, y, z)."""
    procedural: ProceduralConfig = field(default_factory=ProceduralConfig)
    """Built-in motions."""
    use_procedural: bool = True
    """Generate the built-in motions."""
    fps: float = 50.0
    """Output rate (Hz): the policy rate."""
    smoothing_hz: float = 6.0
    """Cut-off of the zero-phase low-pass on joint and base trajectories (0 disables)."""
    ik: IkConfig = field(default_factory=IkConfig)
    """Per-frame IK."""
    contacts: ContactConfig = field(default_factory=ContactConfig)
    """Contact detection."""
    quality: QualityConfig = field(default_factory=QualityConfig)
    """Drop thresholds."""
    write_mcap: bool = True
    """Write motions.mcap."""
    write_plots: bool = True
    """Write plots/<clip>.png."""
    min_kept_s: float = 0.0
    """Fail the stage if less kept motion than this (s)."""
    require_all_kinds: bool = False
    """Fail the stage unless every procedural kind has a kept clip."""

    def __post_init__(self) -> None:
        require(self.skeleton in BUILTIN or self.skeleton.endswith((".yaml", ".yml")), "skeleton",
                f"unknown skeleton {self.skeleton!r}: use one of {', '.join(BUILTIN)} or a path to a .yaml profile")
        require(self.units == "auto" or self.units in UNIT_SCALE, "units",
                f"expected auto or one of {', '.join(UNIT_SCALE)}, got {self.units!r}")
        require(self.up in ("auto", "y", "z"), "up", f"expected auto, y or z, got {self.up!r}")
        require(self.fps >= 10, "fps", "must be >= 10 Hz")
        require(0 <= self.smoothing_hz < self.fps / 2, "smoothing_hz", "must be in [0, fps/2)")
        require(self.min_kept_s >= 0, "min_kept_s", "must be >= 0")
        require(bool(self.bvh) or self.use_procedural, "bvh", "no sources: give BVH paths or use_procedural: true")
