"""Typed config of the batched G1 parkour env (built with ``shared.config.build``).

Defaults follow FACTS §1-§5 (Project Instinct parkour, mjlab). Every switchable
part (a noise model, a randomisation) has an ``enabled`` flag and its range here;
the train stage nests ``EnvConfig`` under its own config as ``env``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from shared.config import require


def _range(rng: tuple[float, float], key: str) -> None:
    require(all(math.isfinite(v) for v in rng), key, f"must be finite, got {list(rng)}")
    require(rng[0] <= rng[1], key, f"min {rng[0]} is greater than max {rng[1]}")


@dataclass
class TerrainConfig:
    """Where the terrain comes from: terrain_gen's artifacts, or a generated flat grid."""

    heightfield: Path | None = None
    """terrain_gen's heightfield .npz; None builds a flat grid of ``flat_rows x flat_cols`` tiles."""
    tiles: Path | None = None
    """terrain_gen's tiles.parquet (spawn pose, goals, type, difficulty per tile); required with heightfield."""
    tile_size: float = 8.0
    """Tile side (m) of the generated flat grid."""
    flat_rows: int = 2
    """Difficulty rows of the generated flat grid."""
    flat_cols: int = 2
    """Type columns of the generated flat grid."""
    flat_resolution: float = 0.1
    """Cell size (m) of the generated flat grid."""
    flat_goal_distance: float = 3.7
    """Distance (m) from spawn to goal on the generated flat tiles (FACTS §4)."""
    spawn_xy_noise: float = 0.1
    """Half-width (m) of the uniform noise on the spawn position (FACTS §5 reset pose +-0.1)."""
    spawn_yaw_noise: float = 0.3
    """Half-width (rad) of the uniform noise around the spawn yaw."""
    border_margin: float = 0.5
    """Out of bounds when the base is closer than this (m) to the heightfield's edge."""

    def __post_init__(self) -> None:
        require(self.tile_size > 0, "tile_size", f"must be > 0, got {self.tile_size}")
        require(self.flat_rows >= 1 and self.flat_cols >= 1, "flat_rows",
                f"flat grid needs >= 1 row and column, got {self.flat_rows}x{self.flat_cols}")
        require(self.flat_resolution > 0, "flat_resolution", f"must be > 0, got {self.flat_resolution}")
        require(0 < self.flat_goal_distance < self.tile_size, "flat_goal_distance",
                f"must be in (0, tile_size), got {self.flat_goal_distance}")
        require((self.heightfield is None) == (self.tiles is None), "tiles",
                "heightfield and tiles must be given together (both from terrain_gen) or both left out")
        require(self.spawn_xy_noise >= 0 and self.spawn_yaw_noise >= 0, "spawn_xy_noise", "must be >= 0")


@dataclass
class CommandConfig:
    """Velocity commands: joystick-like velocity episodes and goal-directed ones (FACTS §5).

    Each episode draws its mode: with probability ``velocity_fraction`` a *velocity* episode
    (vx, vy and yaw rate drawn uniformly from the current ranges, resampled every
    ``resample_s``, as a joystick gives them), otherwise a *goal* episode (steer to the tile's
    goals, forward speed limit from ``lin_vel_x``). The command curriculum widens the velocity
    ranges from ``initial_*`` to the full ``*_range`` as the velocity episodes' tracking improves.
    """

    position_gain: float = 2.0
    """Goal mode: commanded velocity = gain x position error to the current goal (base frame)."""
    lin_vel_x: tuple[float, float] = (0.45, 0.8)
    """Goal mode: range of the per-env forward speed limit (m/s), resampled with the command."""
    lin_vel_y_max: float = 0.0
    """Goal mode: lateral speed limit (m/s); 0 steers by yaw alone, as the parkour config does."""
    yaw_gain: float = 1.0
    """Goal mode: yaw-rate command = gain x heading error to the goal."""
    yaw_rate_max: float = 1.0
    """Goal mode: yaw-rate limit (rad/s)."""
    velocity_fraction: float = 0.5
    """Share of episodes (drawn per episode) in velocity mode; the rest are goal-directed."""
    lin_vel_x_range: tuple[float, float] = (-0.5, 1.0)
    """Velocity mode: full forward speed range (m/s)."""
    lin_vel_y_range: tuple[float, float] = (-0.3, 0.3)
    """Velocity mode: full lateral speed range (m/s)."""
    yaw_rate_range: tuple[float, float] = (-1.0, 1.0)
    """Velocity mode: full yaw-rate range (rad/s)."""
    initial_lin_vel_x: tuple[float, float] = (0.3, 0.7)
    """Velocity mode: forward range at curriculum level 0 (about the reference walks' G1 speeds)."""
    initial_lin_vel_y: tuple[float, float] = (-0.1, 0.1)
    """Velocity mode: lateral range at curriculum level 0."""
    initial_yaw_rate: tuple[float, float] = (-0.3, 0.3)
    """Velocity mode: yaw-rate range at curriculum level 0."""
    curriculum: bool = True
    """Widen the velocity ranges as tracking improves (else the full ranges from the start)."""
    curriculum_step: float = 0.1
    """Level added (of 1) each time the velocity episodes ending in a step track well enough."""
    curriculum_threshold: float = 0.6
    """Mean linear tracking score exp(-|v_cmd - v|^2/std^2) over the full episode length (a fall scores the
    rest as 0) of the velocity episodes ending in a step, above which the ranges widen."""
    curriculum_episodes: int = 64
    """Velocity episodes that must end between two curriculum decisions; their mean tracking decides (so
    one well-tracked episode ending alone cannot raise the level, and a step widens at most once a batch)."""
    resample_s: tuple[float, float] = (8.0, 12.0)
    """Interval (s) between command (velocity mode) or speed-limit (goal mode) resamples."""
    standing_fraction: float = 0.05
    """Share of envs (drawn per episode) that get a zero command for the whole episode."""
    stop_fraction: float = 0.0
    """Velocity mode: share of the resamples (drawn per resample) whose new command is zero, so episodes
    hold walk-to-stop transitions, as the harness's goal mode does at the last goal (Isaac Lab draws its
    standing envs per resample, too); ``standing_fraction`` covers whole standing episodes."""
    first_goal_fraction: float = 0.0
    """Goal mode: share of the goal episodes (drawn per episode) whose sequence ends at the tile's first goal,
    so they arrive and then stand out the episode, as the harness's traversal does (``protocol.goals`` 1);
    the rest steer through all the tile's goals, which a 20 s episode rarely finishes."""
    goal_radius: float = 0.4
    """A goal counts as reached within this distance (m) (FACTS §4)."""
    stand_threshold: float = 0.1
    """Commands below this norm are zeroed and count as standing (stand-still on, air time off)."""

    def __post_init__(self) -> None:
        for k in ("lin_vel_x", "resample_s", "lin_vel_x_range", "lin_vel_y_range", "yaw_rate_range",
                  "initial_lin_vel_x", "initial_lin_vel_y", "initial_yaw_rate"):
            _range(getattr(self, k), k)
        for init, full in (("initial_lin_vel_x", "lin_vel_x_range"), ("initial_lin_vel_y", "lin_vel_y_range"),
                           ("initial_yaw_rate", "yaw_rate_range")):
            lo, hi = getattr(self, init)
            flo, fhi = getattr(self, full)
            require(flo <= lo and hi <= fhi, init, f"{[lo, hi]} must lie inside {full} {[flo, fhi]}")
        require(self.resample_s[0] > 0, "resample_s", "must be > 0")
        for k in ("standing_fraction", "stop_fraction", "velocity_fraction", "first_goal_fraction"):
            require(0.0 <= getattr(self, k) <= 1.0, k, f"must be in [0, 1], got {getattr(self, k)}")
        require(0 < self.curriculum_step <= 1, "curriculum_step", "must be in (0, 1]")
        require(0 < self.curriculum_threshold < 1, "curriculum_threshold", "must be in (0, 1)")
        require(self.curriculum_episodes >= 1, "curriculum_episodes", "must be >= 1")
        require(self.goal_radius > 0, "goal_radius", f"must be > 0, got {self.goal_radius}")
        require(self.position_gain > 0, "position_gain", f"must be > 0, got {self.position_gain}")
        require(self.stand_threshold >= 0, "stand_threshold", "must be >= 0")

    def ranges(self, level: float) -> dict[str, tuple[float, float]]:
        """Velocity-mode ranges at curriculum ``level`` in [0, 1] (linear from initial to full)."""
        out = {}
        for key, init, full in (("lin_vel_x", self.initial_lin_vel_x, self.lin_vel_x_range),
                                ("lin_vel_y", self.initial_lin_vel_y, self.lin_vel_y_range),
                                ("yaw_rate", self.initial_yaw_rate, self.yaw_rate_range)):
            out[key] = (init[0] + level * (full[0] - init[0]), init[1] + level * (full[1] - init[1]))
        return out


@dataclass
class RewardConfig:
    """Weight of each reward term; a weight of 0 switches the term off.

    Each term's value is multiplied by its weight and by the control step (0.02 s), as Isaac Lab
    and mjlab do, so weights are per second. The defaults follow the public G1 velocity tasks
    (FACTS §5b: Isaac Lab's G1 rough task, unitree_rl_gym's G1, mjlab): linear tracking dominates
    (standing still must not earn most of the reward), a fall costs a termination penalty instead
    of a large alive bonus paying for standing, and steps are rewarded only while a move is commanded.
    """

    track_lin_vel: float = 2.0
    """exp(-|v_cmd_xy - v_xy|^2 / std^2)."""
    velocity_progress: float = 0.0
    """min(v . c_hat, |c|) / |c|: speed along the command, linear up to the commanded speed (Extreme
    Parkour's goal-velocity term). Unlike the exp kernel it pays for the first 0.1 m/s out of a stand."""
    track_ang_vel: float = 0.5
    """exp(-(w_cmd_z - w_z)^2 / std^2)."""
    track_heading_rate: float = 0.0
    """exp(-(w_cmd_z - heading rate)^2 / std^2), the heading rate being the net turn per second over the last
    ``heading_window_s``. A walking pelvis sways in yaw at +-0.6-0.8 rad/s within each step, which swamps
    ``track_ang_vel``'s instantaneous kernel; over one gait period the sway averages out and the net turn
    is left."""
    goal_heading: float = 0.0
    """exp(-|bearing of the current goal|), in goal episodes while a goal is left (Extreme Parkour's
    tracking_yaw). The goal command's yaw rate is the bearing (x ``yaw_gain``), so this pays for a heading
    held toward the goal, a per-step state that the gait's yaw sway moves by only ~0.1 rad, where the
    yaw-rate kernels see +-0.7 rad/s of sway."""
    goal_velocity: float = 0.0
    """min(v . goal direction, limit) / limit, v the world xy base velocity, in goal episodes while a goal is
    left (Extreme Parkour's tracking_goal_vel). A goal command is always base-forward, so track_lin_vel pays
    for walking in any direction; this pays only for closing on the goal."""
    alive: float = 0.0
    """1 per step while not terminated."""
    termination: float = -200.0
    """1 on the step an episode terminates (a fall; not a time-out)."""
    feet_air_time: float = 0.5
    """Biped air time, positive only: in single stance, the shorter of the feet's current air or
    contact times, capped at the threshold, while a move is commanded."""
    feet_clearance: float = 0.0
    """|h_left - h_right|, the feet's height difference above the terrain, capped at ``clearance_cap``, while
    a move is commanded. Unlike air time it pays from the first centimetre a foot lifts (a swing that has
    not yet left the ground, or a lunge on both feet, earns 0 air time but not 0 here)."""
    gait_contact: float = 0.0
    """Mean over the feet of [contact == the gait clock's stance] (unitree_rl_gym's G1 ``contact``
    term), while a move is commanded; needs ``env.gait.clock`` (the policy must see the schedule)."""
    gait_clearance: float = 0.0
    """The gait clock's swing foot's height above its stance foot, clipped to +-``clearance_cap`` (lifting
    the wrong foot costs), 0 in double support, while a move is commanded; needs ``env.gait.clock``.
    feet_clearance with the schedule's sign: it pays the first centimetre of the right lift."""
    feet_swing_height: float = 0.0
    """Sum over the feet in the air of (height above the terrain - ``swing_height_target``)^2
    (unitree_rl_gym's G1 term; penalised)."""
    feet_slide: float = -0.1
    """sum of foot xy speed while in contact."""
    flat_orientation: float = -1.0
    """|projected gravity xy|^2."""
    lin_vel_z: float = -2.0
    """Base vertical speed squared."""
    ang_vel_xy: float = -0.05
    """Base roll and pitch rate squared."""
    base_height: float = -10.0
    """(base height above the terrain - base_height_target)^2."""
    action_rate: float = -0.005
    """|a_t - a_{t-1}|^2."""
    joint_limits: float = -1.0
    """Amount by which joints exceed the soft limits."""
    torques: float = -1.5e-7
    """sum of actuator torque^2."""
    joint_acc: float = -1.25e-7
    """sum of joint acceleration^2."""
    undesired_contacts: float = -1.0
    """Number of non-foot bodies touching the terrain."""
    stand_still: float = -0.3
    """|q - q_default|_1 while the command is below the stand threshold."""
    stand_drift: float = 0.0
    """|v_xy| of the base while the command is below the stand threshold: a robot told to stop that steps
    in place (``env.gait.stand_amplitude``) should not walk on; the exp tracking kernel pays 0.44 of its
    weight even at 0.45 m/s."""
    joint_deviation_hip: float = -0.1
    """|q - q_default|_1 of the hip yaw and roll joints."""
    joint_deviation_waist: float = -0.1
    """|q - q_default|_1 of the waist joints."""
    joint_deviation_arms: float = -0.05
    """|q - q_default|_1 of the shoulder, elbow and wrist joints (light: the style reward swings them)."""
    tracking_std: float = 0.5
    """std of the exp tracking kernels."""
    heading_window_s: float = 1.0
    """Window (s) of ``track_heading_rate``'s heading rate: one gait period (``env.gait.period_s``) cancels
    the in-cycle sway."""
    progress_min_speed: float = 0.2
    """Commands slower than this (m/s) get no velocity_progress (the ratio is ill-conditioned near 0)."""
    clearance_cap: float = 0.1
    """Cap (m) of the feet_clearance term (about a G1 swing's foot lift)."""
    swing_height_target: float = 0.08
    """Foot height (m) above the terrain that feet_swing_height wants in the air (unitree_rl_gym's G1)."""
    air_time_threshold: float = 0.4
    """Cap (s) of the biped air-time term (a normal G1 swing lasts 0.3-0.4 s)."""
    base_height_target: float | None = None
    """Target base height above the terrain (m); None: the G1's default stance height."""

    def __post_init__(self) -> None:
        require(self.tracking_std > 0, "tracking_std", f"must be > 0, got {self.tracking_std}")
        require(self.air_time_threshold > 0, "air_time_threshold", "must be > 0")
        require(self.clearance_cap > 0, "clearance_cap", "must be > 0")
        require(self.swing_height_target > 0, "swing_height_target", "must be > 0")
        require(self.progress_min_speed > 0, "progress_min_speed", "must be > 0")
        require(self.heading_window_s > 0, "heading_window_s", "must be > 0")
        require(self.base_height_target is None or self.base_height_target > 0, "base_height_target", "must be > 0")

    def weights(self) -> dict[str, float]:
        """Term name -> weight, for the terms in ``rewards.TERMS``."""
        return {k: getattr(self, k) for k in (
            "track_lin_vel", "velocity_progress", "track_ang_vel", "track_heading_rate", "goal_heading", "goal_velocity", "alive", "termination", "feet_air_time", "feet_clearance",
            "gait_contact", "gait_clearance", "feet_swing_height", "feet_slide",
            "flat_orientation", "lin_vel_z", "ang_vel_xy", "base_height", "action_rate", "joint_limits", "torques",
            "joint_acc", "undesired_contacts", "stand_still", "stand_drift", "joint_deviation_hip", "joint_deviation_waist",
            "joint_deviation_arms")}


@dataclass
class TerminationConfig:
    """Episode ends (FACTS §5)."""

    episode_length_s: float = 20.0
    """Timeout (s), reported as time_outs."""
    max_tilt: float = 1.0
    """Terminate when the base tilts more than this (rad) from upright."""
    min_base_height: float = 0.5
    """Terminate when the pelvis is lower than this (m) above the terrain under it."""
    torso_contact: bool = True
    """Terminate when the torso or pelvis touches the terrain."""
    contact_force_threshold: float = 1.0
    """Contact force (N) that counts as touching."""
    max_joint_vel: float = 100.0
    """Joint speed (rad/s) above which the physics counts as unstable (env reset alone, logged)."""
    joint_limit_ratio: float | None = None
    """Terminate when a joint's encoder reading leaves its [lower, upper] range scaled by this about the
    range's middle: the deploy runtime damps the robot there (its ``safety.joint_limit_ratio``, 1.05), so
    a policy that drives joints into their stops in sim fails on the robot. None: off."""

    def __post_init__(self) -> None:
        require(self.episode_length_s > 0, "episode_length_s", f"must be > 0, got {self.episode_length_s}")
        require(self.joint_limit_ratio is None or self.joint_limit_ratio >= 1.0, "joint_limit_ratio",
                f"must be >= 1 (a share of the joint range; below 1 the default pose may trip), "
                f"got {self.joint_limit_ratio}")


@dataclass
class DepthNoiseConfig:
    """Depth noise models (FACTS §3); each switchable, ``level`` scales its strength."""

    gaussian: bool = True
    """Add N(0, (gaussian_std * level)^2) metres per pixel."""
    gaussian_std: float = 0.02
    """Base std (m) of the Gaussian noise."""
    dropout: bool = True
    """Random holes: pixels read as max range with probability dropout_prob * level."""
    dropout_prob: float = 0.02
    """Base hole probability per pixel."""
    edge_artifacts: bool = True
    """Pixels next to a depth edge (stereo shadow) read as max range with probability edge_prob * level."""
    edge_prob: float = 0.3
    """Base probability at an edge pixel."""
    edge_threshold: float = 0.1
    """Depth jump (m) between neighbouring pixels that counts as an edge."""
    latency: bool = True
    """Per-episode 0-1 frame delay."""
    latency_prob: float = 0.5
    """Probability that an episode sees the previous frame."""
    pose_jitter: bool = True
    """Per-episode camera pose error."""
    pose_jitter_pos: float = 0.01
    """Half-width (m) of the camera position error, times level."""
    pose_jitter_rot: float = 0.035
    """Half-width (rad) of the camera pitch/yaw/roll error, times level (~2 deg)."""
    level: float = 1.0
    """Global strength of all enabled noise models (0 = clean)."""
    # The models below are off by default (training does not use them); distill_eval sweeps them.
    latency_frames: int = 1
    """Frames (20 ms each at 50 Hz) a delayed episode lags behind; > 1 models 40-320 ms latency."""
    frozen_prob: float = 0.0
    """Probability per step (times level) that the camera delivers no new frame (the last image repeats)."""
    extra_blur_sigma: float = 0.0
    """Sigma (px, times level) of a Gaussian blur applied after the standard k3 one (defocus, motion)."""
    range_noise: float = 0.0
    """Stereo-like range-dependent noise: N(0, (range_noise * level * d^2)^2) metres at depth d (1/m)."""
    own_generator: bool = False
    """Draw the depth noise from a generator of its own (seeded ``seed + 1``), so that changing a noise
    setting changes nothing but the depth input (evaluation); False shares the env's generator."""

    def __post_init__(self) -> None:
        for k in ("gaussian_std", "dropout_prob", "edge_prob", "edge_threshold", "latency_prob",
                  "pose_jitter_pos", "pose_jitter_rot", "level", "frozen_prob", "extra_blur_sigma", "range_noise"):
            require(getattr(self, k) >= 0, k, f"must be >= 0, got {getattr(self, k)}")
        for k in ("dropout_prob", "edge_prob", "latency_prob", "frozen_prob"):
            require(getattr(self, k) <= 1, k, f"must be <= 1, got {getattr(self, k)}")
        require(1 <= self.latency_frames <= 16, "latency_frames", f"must be in [1, 16], got {self.latency_frames}")


@dataclass
class DepthConfig:
    """Ray-cast depth camera (FACTS §3)."""

    enabled: bool = True
    """Compute the depth group; False leaves it out of the observations (proprioception only)."""
    width: int = 64
    """Full image width (px) before cropping."""
    height: int = 36
    """Full image height (px) before cropping."""
    fov_x_deg: float = 89.5
    """Horizontal field of view (deg)."""
    fov_y_deg: float = 58.3
    """Vertical field of view (deg)."""
    near: float = 0.1
    """Minimum range (m)."""
    far: float = 2.5
    """Maximum range (m); misses read as far."""
    crop_top: int = 18
    """Rows removed from the top."""
    crop_bottom: int = 0
    """Rows removed from the bottom."""
    crop_left: int = 16
    """Columns removed from the left."""
    crop_right: int = 16
    """Columns removed from the right."""
    blur: bool = True
    """Gaussian blur k3 sigma 1 after cropping."""
    update_every: int = 1
    """Refresh the image every this many control steps (1 = 50 Hz)."""
    noise: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)
    """Noise models."""

    def __post_init__(self) -> None:
        require(self.width > 0 and self.height > 0, "width", "image size must be > 0")
        require(0 < self.fov_x_deg < 180 and 0 < self.fov_y_deg < 180, "fov_x_deg", "FOV must be in (0, 180)")
        require(0 < self.near < self.far, "near", f"need 0 < near < far, got {self.near}, {self.far}")
        require(self.crop_top + self.crop_bottom < self.height, "crop_top", "crop removes every row")
        require(self.crop_left + self.crop_right < self.width, "crop_left", "crop removes every column")
        require(self.update_every >= 1, "update_every", "must be >= 1")

    @property
    def out_shape(self) -> tuple[int, int]:
        """(rows, cols) of the processed image: 18 x 32 by default."""
        return (self.height - self.crop_top - self.crop_bottom, self.width - self.crop_left - self.crop_right)


@dataclass
class HeightScanConfig:
    """Privileged height scan around the base (legged_gym style grid, in the yaw frame)."""

    size_x: float = 1.6
    """Grid length (m) along the heading."""
    size_y: float = 1.0
    """Grid width (m)."""
    resolution: float = 0.1
    """Grid spacing (m)."""
    clip: float = 1.0
    """Heights relative to the base are clipped to +-clip (m)."""

    def __post_init__(self) -> None:
        require(self.resolution > 0, "resolution", f"must be > 0, got {self.resolution}")
        require(self.size_x >= 0 and self.size_y >= 0, "size_x", "must be >= 0")

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(nx, ny) points of the x-major grid (shared/sim/heightmap.py ``scan_pattern``)."""
        return int(round(self.size_x / self.resolution)) + 1, int(round(self.size_y / self.resolution)) + 1


@dataclass
class ObservationConfig:
    """Observation groups (shared/policy_obs.py, shared/amp_state.py)."""

    noise: bool = True
    """Add the uniform noise of shared/policy_obs.NOISE to the policy group."""
    noise_scale: float = 1.0
    """Multiplier of every noise half-width."""
    height_scan: HeightScanConfig = field(default_factory=HeightScanConfig)
    """Privileged height scan group."""

    def __post_init__(self) -> None:
        require(self.noise_scale >= 0, "noise_scale", "must be >= 0")


@dataclass
class RandomizationConfig:
    """Domain randomisation (FACTS §5), each switchable; drawn per episode at reset unless noted."""

    friction: bool = True
    """Per-env friction coefficient of every geom."""
    friction_range: tuple[float, float] = (0.3, 1.6)
    """Sliding friction range."""
    base_mass: bool = True
    """Added pelvis mass."""
    base_mass_range: tuple[float, float] = (-1.0, 3.0)
    """Added mass (kg)."""
    base_com: bool = True
    """Torso centre-of-mass offset."""
    base_com_range: float = 0.025
    """Half-width (m) of the COM offset per axis."""
    pd_gains: bool = True
    """Scale of actuator Kp and Kd."""
    kp_range: tuple[float, float] = (0.9, 1.1)
    """Kp multiplier."""
    kd_range: tuple[float, float] = (0.9, 1.1)
    """Kd multiplier."""
    joint_offsets: bool = True
    """Encoder calibration error: the encoders read q + offset (per joint, per episode); the policy sees that
    reading and the PD acts on it, as on the robot."""
    joint_offset_range: float = 0.15
    """Half-width (rad) of the offset (FACTS §5)."""
    pushes: bool = True
    """Random base velocity kicks."""
    push_interval_s: tuple[float, float] = (1.0, 3.0)
    """Time (s) between pushes."""
    push_vel_xy: float = 0.5
    """Half-width (m/s) of the xy velocity kick."""
    actuator_delay: bool = True
    """Per-episode delay of the PD targets."""
    actuator_delay_steps: tuple[int, int] = (0, 2)
    """Delay range (physics steps)."""
    delay_in_engine: bool = True
    """Simulate the delay with MuJoCo's actuator history (a per-env ``actuator_delay``), so the four
    physics steps of a control step are one batch call; False writes ctrl before each physics step
    instead (four calls). Bit-identical results (tests/test_sim_env.py). Backends without the
    history (MuJoCo-Warp here) always use the ctrl schedule."""
    reset_joint_pos: float = 0.1
    """Half-width (rad) of the reset joint position noise (FACTS §5)."""
    reset_base_vel: float = 0.2
    """Half-width (m/s, rad/s) of the reset base velocity noise (FACTS §5)."""

    def __post_init__(self) -> None:
        for k in ("friction_range", "base_mass_range", "kp_range", "kd_range", "push_interval_s"):
            _range(getattr(self, k), k)
        require(self.friction_range[0] > 0, "friction_range", "must be > 0")
        require(self.kp_range[0] > 0 and self.kd_range[0] > 0, "kp_range", "gain multipliers must be > 0")
        require(self.push_interval_s[0] > 0, "push_interval_s", "must be > 0")
        lo, hi = self.actuator_delay_steps
        require(0 <= lo <= hi <= 3, "actuator_delay_steps",
                f"must satisfy 0 <= min <= max < decimation (4), got {[lo, hi]}")
        for k in ("base_com_range", "joint_offset_range", "push_vel_xy", "reset_joint_pos", "reset_base_vel"):
            require(getattr(self, k) >= 0, k, f"must be >= 0, got {getattr(self, k)}")


@dataclass
class CurriculumConfig:
    """Terrain curriculum between difficulty rows (rule in curriculum.py)."""

    enabled: bool = True
    """Move envs between rows at reset."""
    max_init_level: int = 0
    """Envs start on a random row in [0, max_init_level]."""
    promote_fraction: float = 0.5
    """Promote when the robot walked more than this share of the tile size (or reached its goal)."""
    demote_fraction: float = 0.5
    """Demote when it walked less than this share of the commanded distance."""

    def __post_init__(self) -> None:
        require(self.max_init_level >= 0, "max_init_level", "must be >= 0")
        require(0 < self.promote_fraction and 0 < self.demote_fraction, "promote_fraction", "must be > 0")


@dataclass
class ReferenceInitConfig:
    """Reference-state initialisation from motion_retarget's motions.parquet."""

    motions: Path | None = None
    """Path of motions.parquet (the train stage fills in its dependency); required when probability > 0."""
    probability: float = 0.0
    """Share of resets that start from a random reference frame."""

    def __post_init__(self) -> None:
        require(0.0 <= self.probability <= 1.0, "probability", f"must be in [0, 1], got {self.probability}")


@dataclass
class GaitConfig:
    """A gait clock (unitree_rl_gym's G1 recipe): a cycle phase phi = (t / period) mod 1 from the start
    of the episode; the left foot's stance is phi < stance_fraction, the right foot's half a cycle later.
    With ``clock`` on, (sin 2 pi phi, cos 2 pi phi) is appended to o_t (shared/policy_obs.py) and the
    ``gait_contact`` reward pays feet that follow the schedule; the robot side runs the same clock."""

    clock: bool = False
    """Append the gait phase to the policy observation (96 -> 98 features)."""
    period_s: float = 0.8
    """One gait cycle (s): two steps (unitree_rl_gym's G1: 0.8 s)."""
    stance_fraction: float = 0.55
    """Share of the cycle each foot is in stance (> 0.5: a short double support)."""
    reference_clip: str | None = None
    """A motions.parquet clip (e.g. ``walk_1.0``) whose mean cycle, resampled to the period, the PD target
    follows with the action as a residual (shared/sim/gait.py); None: the action is around the default pose."""
    motions: Path | None = None
    """motions.parquet of ``reference_clip`` (the train stage fills in its dependency)."""
    cycle_offsets: list[list[float]] | None = None
    """The resolved cycle [K, 29] (joint offsets from the default pose by phase bin); the train stage
    records it in train_cfg.json so evaluation, distillation and deploy rebuild the same env without
    motions.parquet. Takes precedence over ``motions``."""
    cycle_speed: float | None = None
    """The resolved cycle's forward speed (m/s), with ``cycle_offsets``."""
    stand_amplitude: float = 0.0
    """The reference's least amplitude, a stand command's included: 0 stands on the default pose; > 0 steps
    in place on the cycle (as unitree_rl_gym's G1 keeps stepping at a zero command), so a stop does not
    drop a walking policy's reference at once (``python -m stages.train.stop_probe``)."""
    turn_clips: list[str] | None = None
    """Two motions.parquet clips, [turning left, turning right] (e.g. ``walk_turn_left_0.5``,
    ``walk_turn_right_0.5``): half their cycles' difference is added to the target x yaw command / their
    rate, clipped to +-1 (shared/sim/gait.py, ``turn_cycle``), and a turn steps at the larger of the speed
    and the turn amplitude. A turning prior as the walking cycle is a stepping one; needs ``reference_clip``."""
    turn_offsets: list[list[float]] | None = None
    """The resolved turn cycle [K, 29], recorded in train_cfg.json as ``cycle_offsets`` is."""
    turn_rate: float | None = None
    """The resolved turn cycle's yaw rate (rad/s), with ``turn_offsets``."""

    def __post_init__(self) -> None:
        require(self.period_s > 0, "period_s", f"must be > 0, got {self.period_s}")
        steps = self.period_s / 0.02
        require(self.reference_clip is None or abs(steps - round(steps)) < 1e-6, "period_s",
                f"a reference cycle needs a whole number of 0.02 s control steps, got {self.period_s}")
        require(0.0 <= self.stand_amplitude <= 1.0, "stand_amplitude", f"must be in [0, 1], got {self.stand_amplitude}")
        if self.turn_clips is not None:
            require(len(self.turn_clips) == 2, "turn_clips", f"expected [left clip, right clip], got {self.turn_clips}")
        # the resolved cycles train_cfg.json records: the walking cycle and the turn cycle, checked alike
        for rows_key, value_key, source in (("cycle_offsets", "cycle_speed", "reference_clip"),
                                            ("turn_offsets", "turn_rate", "turn_clips")):
            rows, value = getattr(self, rows_key), getattr(self, value_key)
            require((rows is None) == (value is None), value_key, f"{rows_key} and {value_key} come together")
            if rows is None:
                continue
            require(getattr(self, source) is not None, rows_key, f"a resolved cycle needs its {source}")
            k = int(round(steps))
            require(len(rows) == k and all(len(r) == 29 for r in rows), rows_key,
                    f"expected [{k}, 29] (period_s / 0.02 phase bins x joints)")
            require(value > 0, value_key, f"must be > 0, got {value}")
        require(0 < self.stance_fraction < 1, "stance_fraction", f"must be in (0, 1), got {self.stance_fraction}")


@dataclass
class EnvConfig:
    """The batched G1 parkour env."""

    num_envs: int = 64
    """Number of envs (one robot each, over the shared terrain)."""
    backend: Literal["cpu", "warp"] = "cpu"
    """Physics backend: CPU MuJoCo (mujoco.batch.Batch) or MuJoCo-Warp."""
    nthread: int = 0
    """Threads of the CPU backend's batch and of the depth kernels (0 = all cores)."""
    persistent_physics: bool = True
    """CPU backend: one MjData per env (mujoco.batch ``persistent=True``), so a step continues from
    the position/velocity stages the last one computed instead of reloading the env's state and
    recomputing them, collision detection included (-4% CPU time per control step at 256 envs).
    Bit-identical results either way (tests/test_sim_env.py); ~0.15 MB more memory per env."""
    device: str = "cpu"
    """Torch device of the observations and actions (and of MuJoCo-Warp: the same CUDA device)."""
    warp_nconmax: int = 0
    """MuJoCo-Warp contacts per env (0 = sized from the model); an overflow names the size to set."""
    warp_njmax: int = 0
    """MuJoCo-Warp constraint rows per env (0 = sized from the model)."""
    seed: int = 0
    """Seed of every random draw in the env."""
    action_clip: float = 100.0
    """Actions are clipped to +-action_clip before scaling."""
    action_joints: list[str] | None = None
    """The joints the policy drives, as regexes over the G1 joint names (full match); the others hold
    the default pose (plus the reference cycle's offsets when it is on) under their PD. The action then
    has one entry per driven joint, in joint order; the env's observations and rewards still see all 29
    (the held ones at 0). None: all 29. unitree_rl_gym trains the G1 on its 12 leg joints:
    [".*_hip_.*", ".*_knee_joint", ".*_ankle_.*"]."""
    friction_cone: Literal["elliptic", "pyramidal"] = "elliptic"
    """MuJoCo's friction cone (``opt.cone``; shared.g1.mujoco_model sets elliptic, the exact Coulomb cone).
    ``pyramidal`` (MuJoCo's default) approximates it by 4 edges per foot contact and makes a physics step
    of a walking G1 ~23% cheaper with the Newton solver (one mj_step on the cpu teacher's walking states:
    98 against 127 us), an iteration of the cpu teacher 11-18% (benchmarks/train_iteration.py); a teacher
    trained on the elliptic cone keeps most of its harness success under it, but the cpu teacher trained on
    the pyramidal one reached 2 of 180 (16-25 on the elliptic: stages/distill_eval/README.md, "Pyramidal
    friction cones")."""
    torch_threads: int = 1
    """Torch intra-op threads inside env calls (restored after). MuJoCo's batch threads keep the
    cores busy between calls, and a second torch thread then stalls every parallel op (measured
    40x slower on 2 cores); the learner keeps its own thread count."""
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    commands: CommandConfig = field(default_factory=CommandConfig)
    rewards: RewardConfig = field(default_factory=RewardConfig)
    terminations: TerminationConfig = field(default_factory=TerminationConfig)
    depth: DepthConfig = field(default_factory=DepthConfig)
    observations: ObservationConfig = field(default_factory=ObservationConfig)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    reference_init: ReferenceInitConfig = field(default_factory=ReferenceInitConfig)
    gait: GaitConfig = field(default_factory=GaitConfig)

    def __post_init__(self) -> None:
        require(self.num_envs >= 1, "num_envs", f"must be >= 1, got {self.num_envs}")
        require(self.nthread >= 0, "nthread", f"must be >= 0, got {self.nthread}")
        require(self.warp_nconmax >= 0 and self.warp_njmax >= 0, "warp_nconmax", "buffer sizes must be >= 0")
        require(self.torch_threads >= 1, "torch_threads", f"must be >= 1, got {self.torch_threads}")
        require(self.action_clip > 0, "action_clip", f"must be > 0, got {self.action_clip}")
        if self.action_joints is not None:
            from shared.g1 import select_joints  # not at the top: shared.g1 loads the URDF

            require(len(self.action_joints) > 0, "action_joints", "lists no joint (None drives all 29)")
            try:
                select_joints(self.action_joints, "action_joints")
            except ValueError as e:
                require(False, "action_joints", str(e).removeprefix("action_joints: "))
        require(self.gait.reference_clip is None or self.gait.clock, "gait.reference_clip",
                "a reference cycle follows the gait clock: set env.gait.clock: true so the policy sees its phase")
        for term in ("gait_contact", "gait_clearance"):
            require(getattr(self.rewards, term) == 0 or self.gait.clock, f"rewards.{term}",
                    "pays feet that follow the gait clock's schedule: set env.gait.clock: true so the policy sees it")
