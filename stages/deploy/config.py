"""Typed params of the deploy stage: the bundle's safety bounds and the sim-to-sim gate."""

from __future__ import annotations

from dataclasses import dataclass, field

from shared.config import require


@dataclass
class SafetyParams:
    """The runtime's safety bounds, written into bundle.yaml (see runtime/safety.py)."""

    watchdog_s: float = 0.1
    """Damping when the newest LowState is older than this (s)."""
    max_tilt: float = 1.0
    """Damping above this base tilt (rad); the training termination."""
    joint_limit_ratio: float = 1.05
    """Damping when a joint leaves its URDF range scaled by this about its middle."""
    torque_ratio: float = 1.0
    """PD torque kept within this share of each joint's effort limit (clipped in target space)."""
    max_target_step: float = 0.6
    """Largest joint-target change (rad) per policy step."""
    damping_kd: float = 8.0
    """kd of the damping command (FACTS §8)."""
    depth_timeout_s: float = 0.2
    """Damping when the newest depth frame is older than this (s)."""

    def __post_init__(self) -> None:
        for k, v in vars(self).items():
            require(v > 0, k, f"must be > 0, got {v}")
        require(self.damping_kd <= 10.0, "damping_kd", f"must be <= 10 (the runtime's kd cap), got {self.damping_kd}")
        require(self.joint_limit_ratio <= 1.2, "joint_limit_ratio", f"must be <= 1.2, got {self.joint_limit_ratio}")


@dataclass
class GateConfig:
    """The sim-to-sim gate: the bundle's runtime against the MuJoCo bridge over loopback DDS."""

    policy_s: float = 20.0
    """Seconds of policy control per run (after the ramp and stand)."""
    stand_s: float = 0.5
    """Seconds of stand between the ramp and the policy (the bridge holds the pelvis until the policy starts)."""
    command: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """(vx, vy, yaw rate) sent through the remote's sticks during the policy."""
    latency_ms: float = 0.0
    """Extra LowCmd latency the bridge injects (ms, rounded to 2 ms ticks)."""
    deadline_ms: float = 5.0
    """A policy step that ends later than this after its tick counts as late."""
    max_late_fraction: float = 0.02
    """The gate fails when more policy steps than this share are late."""
    terrain_row: int = 0
    """Difficulty row of the tile of each terrain type (clamped to the rows trained on)."""
    terrain_types: list[str] = field(default_factory=list)
    """Terrain types to run on besides flat ground; empty = every type in the tiles file."""
    min_policy_fraction: float = 0.9
    """The gate fails when fewer policy steps than this share of policy_s / control dt ran."""
    runtime_python: str | None = None
    """Interpreter of the runtime (e.g. a venv with only '.[robot]'); None = this one."""
    timeout_s: float = 180.0
    """A run that takes longer than this (wall clock) fails."""
    max_stand_travel_m: float | None = 2.0
    """Under the zero command, the gate fails when the pelvis ends farther than this (m) from where the policy
    took it: a policy that steps in place (``env.gait.stand_amplitude``) may walk on when told to stop,
    which falls catch nothing of; None skips the check."""

    def __post_init__(self) -> None:
        require(self.policy_s > 0, "policy_s", f"must be > 0, got {self.policy_s}")
        require(self.terrain_row >= 0, "terrain_row", f"must be >= 0, got {self.terrain_row}")
        require(self.stand_s >= 0, "stand_s", f"must be >= 0, got {self.stand_s}")
        require(self.latency_ms >= 0, "latency_ms", f"must be >= 0, got {self.latency_ms}")
        require(self.deadline_ms > 0, "deadline_ms", f"must be > 0, got {self.deadline_ms}")
        require(0 <= self.max_late_fraction < 1, "max_late_fraction", "must be in [0, 1)")
        require(0 < self.min_policy_fraction <= 1, "min_policy_fraction", "must be in (0, 1]")
        require(self.timeout_s > self.policy_s, "timeout_s", "must exceed policy_s")
        require(self.max_stand_travel_m is None or self.max_stand_travel_m > 0, "max_stand_travel_m",
                f"must be > 0 or null, got {self.max_stand_travel_m}")


@dataclass
class DeployConfig:
    """The deploy stage."""

    policy: str = "artifacts/train/parkourformer/policy.onnx"
    """The ONNX policy (a dep): train's or distill_eval's export."""
    train_cfg: str | None = "artifacts/train/parkourformer/train_cfg.json"
    """The training config the policy came from (env: depth, commands, action clip); None = EnvConfig defaults."""
    terrain: str | None = "artifacts/terrain_gen/terrain.npz"
    """The heightfield (a dep) the gate's terrain tiles are on; None = flat ground only."""
    tiles: str | None = "artifacts/train/parkourformer/train_tiles.parquet"
    """The tiles the policy was trained and evaluated on (a dep; with terrain)."""
    ramp_s: float = 2.0
    """Seconds of the ramp from the measured pose to the default pose."""
    require_sim2sim: bool = True
    """A failed gate fails the stage; False publishes the bundle with sim2sim.json marking the failure."""
    gate: GateConfig = field(default_factory=GateConfig)
    safety: SafetyParams = field(default_factory=SafetyParams)

    def __post_init__(self) -> None:
        require(self.ramp_s > 0, "ramp_s", f"must be > 0, got {self.ramp_s}")
        require((self.terrain is None) == (self.tiles is None), "tiles", "terrain and tiles go together (or both null)")
