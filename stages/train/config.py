"""The train stage's typed config: env, model, PPO, prediction loss and AMP.

Everything the rsl-rl ``train_cfg`` dict needs is derived from this one
dataclass (``rsl_rl_cfg``), so pipeline.yaml profiles and ``-s`` overrides are
type-checked before a run starts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import PurePosixPath
from typing import Any, Literal

from shared import policy_obs
from shared.config import require, require_schedule, to_dict
from shared.g1 import CONTROL_DT
from shared.sim.config import EnvConfig, RewardConfig
from stages.train.objectives import AmpConfig, PredictionConfig

ACTORS: dict[str, str] = {
    "parkourformer": "shared.models.parkourformer:ParkourFormerActor",
    "mlp": "shared.models.baselines:MLPActor",
    "moe": "shared.models.baselines:MoEActor",
    "transformer": "shared.models.baselines:TransformerActor",
}
"""Actor name (paper Table 1) -> rsl-rl class path."""


@dataclass
class PPOConfig:
    """rsl-rl PPO settings (FACTS §6)."""

    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    clip_param: float = 0.2
    gamma: float = 0.99
    lam: float = 0.95
    value_loss_coef: float = 1.0
    """c1."""
    entropy_coef: float = 0.008
    """c3."""
    learning_rate: float = 1e-3
    max_grad_norm: float = 1.0
    schedule: Literal["adaptive", "fixed"] = "adaptive"
    desired_kl: float = 0.01

    def __post_init__(self) -> None:
        require(self.num_learning_epochs >= 1, "num_learning_epochs", "must be >= 1")
        require(self.num_mini_batches >= 1, "num_mini_batches", "must be >= 1")
        require(self.learning_rate > 0, "learning_rate", "must be > 0")
        require(0 < self.gamma <= 1 and 0 <= self.lam <= 1, "gamma", "gamma must be in (0, 1], lam in [0, 1]")


@dataclass
class SymmetryConfig:
    """Left-right mirror symmetry of the policy (``stages/train/symmetry.py``, rsl-rl's ``Symmetry``)."""

    augmentation: bool = False
    """Append the mirrored samples to every PPO mini-batch (surrogate and value loss)."""
    mirror_loss_coef: float = 0.0
    """Weight of the mirror loss |pi(M o) - M pi(o)|^2 on the mean action (0: logged only when on)."""
    start_iteration: int = 0
    """Training iteration from which the mirror takes part (before it, plain PPO): from the start it halved
    the cpu teacher's balance in the budget, after it none (distill_eval README, "The mirror after the balance")."""

    def __post_init__(self) -> None:
        require(self.mirror_loss_coef >= 0, "mirror_loss_coef", f"must be >= 0, got {self.mirror_loss_coef}")
        require(self.start_iteration >= 0, "start_iteration", f"must be >= 0, got {self.start_iteration}")
        require(self.start_iteration == 0 or self.enabled, "start_iteration",
                f"{self.start_iteration} is set, but neither augmentation nor mirror_loss_coef turns the mirror on")

    @property
    def enabled(self) -> bool:
        """Whether the mirror takes part in the update at all."""
        return self.augmentation or self.mirror_loss_coef > 0

    def rsl_rl_cfg(self) -> dict[str, Any] | None:
        """rsl-rl's ``symmetry_cfg`` (None when off)."""
        if not self.enabled:
            return None
        return {"use_data_augmentation": self.augmentation, "use_mirror_loss": self.mirror_loss_coef > 0,
                "mirror_loss_coeff": self.mirror_loss_coef, "data_augmentation_func": "stages.train.symmetry:augment",
                "start_iteration": self.start_iteration}


@dataclass
class ModelConfig:
    """Which actor (Table 1) with which switches (Table 3), and the critic."""

    actor: Literal["parkourformer", "mlp", "moe", "transformer"] = "parkourformer"
    """Actor architecture."""
    perception: Literal["depth", "height_scan"] = "depth"
    """What the actor sees of the terrain: the depth image (the paper) or the privileged height scan (a
    teacher for stages/distill_eval's distillation; needs ``env.depth.enabled: false``, so no rendering)."""
    actor_kwargs: dict[str, Any] = field(default_factory=dict)
    """Constructor keys of the chosen actor, e.g. {rgbd_query: false} or {future_to_action: false}."""
    init_noise_std: float = 1.0
    """Initial action std of the Gaussian policy."""
    max_noise_std: float | None = None
    """Upper bound of the action std, or none: rsl-rl's ``GaussianDistribution.std_range``, with the std
    parameter projected under it after every update (``stages/train/noise_cap.py``), so it stays learnable;
    a resumed policy acts with at most this noise."""
    noise_std_schedule: tuple[tuple[int, float], ...] | None = None
    """[[iteration, std], ...]: the action std by training iteration, piecewise-linear and held beyond its
    first and last points (with ``max_noise_std`` at most that); while it is set the std is not learned.
    E.g. [[600, 0.5], [875, 0.25]] holds 0.5 and lowers the noise once a walk is learned."""
    critic_hidden_dims: tuple[int, ...] = (512, 256, 128)
    """Asymmetric critic MLP on the privileged observations."""

    def __post_init__(self) -> None:
        require(self.init_noise_std > 0, "init_noise_std", "must be > 0")
        require(self.max_noise_std is None or self.max_noise_std > 0, "max_noise_std", "must be > 0")
        if self.noise_std_schedule is not None:  # the typed build has made it ((int, float), ...)
            require_schedule(self.noise_std_schedule, "noise_std_schedule", "std")
        require(all(h > 0 for h in self.critic_hidden_dims), "critic_hidden_dims", "must be positive")


@dataclass
class EvaluationConfig:
    """The fixed-protocol evaluation (``evaluate.py``) run before training and after it, on its own envs."""

    steps: int = 500
    """Control steps per episode (10 s); 0 skips the evaluation."""
    modes: tuple[Literal["deterministic", "stochastic"], ...] = ("deterministic", "stochastic")
    """Action modes to measure: the distribution's mean (as deployed) and samples (as in training)."""
    rows: tuple[int, ...] = (0, 1)
    """Difficulty rows of every training type to evaluate."""
    episodes: int = 8
    """Episodes per (type, row) cell, and on the flat grid."""
    speed: tuple[float, float] = (0.5, 0.8)
    """Forward speed command (m/s), drawn once per episode; straight (no lateral or yaw command)."""
    seed: int = 1234
    """Seed of the evaluation envs (the same before and after training)."""
    flat: bool = True
    """Also evaluate on a flat grid ("flat" in evaluation.json)."""
    turn_envs: int = 4
    """Envs per held command of the turn probe (``turn_probe.py``, for ``steps`` on a flat grid, each
    mode): ``heading_rate_<command>`` and ``yaw_following`` in evaluation.json; 0 skips it."""
    stop_envs: int = 4
    """Envs per schedule of the stop probe (``stop_probe.py``: walk 4 s, stop, stand 8 s on a flat grid, each
    mode): ``stop_survival_<schedule>`` in evaluation.json; 0 skips it."""

    def __post_init__(self) -> None:
        require(self.steps >= 0, "steps", f"must be >= 0, got {self.steps}")
        require(len(self.modes) >= 1 and len(set(self.modes)) == len(self.modes), "modes",
                f"must list each mode once, got {list(self.modes)}")
        require(all(r >= 0 for r in self.rows), "rows", "must be >= 0")
        require(self.episodes >= 1, "episodes", "must be >= 1")
        require(self.turn_envs >= 0, "turn_envs", f"must be >= 0, got {self.turn_envs}")
        require(self.stop_envs >= 0, "stop_envs", f"must be >= 0, got {self.stop_envs}")
        require(0 < self.speed[0] <= self.speed[1], "speed", f"must satisfy 0 < min <= max, got {list(self.speed)}")


@dataclass
class WarmStartConfig:
    """Behaviour cloning of the actor on the reference clips before PPO (off by default)."""

    enabled: bool = False
    """Run the warm start before the first PPO iteration (not on resume)."""
    kinds: tuple[str, ...] = ("stand", "walk", "walk_turn")
    """Clip kinds to imitate (motions.parquet ``clips[].kind``): the flat-ground ones."""
    num_envs: int = 128
    """Envs of the replay (samples per gradient step)."""
    steps: int = 800
    """Replay steps, one gradient step each."""
    window_s: float = 2.0
    """Each env replays this long from a random clip frame, then jumps to another."""
    command_window_s: float = 1.0
    """The command of a frame is the clip's base velocity averaged over this window around it."""
    learning_rate: float = 5e-4
    """Adam step size of the warm start (its own optimiser; PPO's starts fresh)."""
    prediction_coef: float = 1.0
    """Weight of the prediction-head loss (models with a prediction head)."""

    def __post_init__(self) -> None:
        require(self.num_envs >= 1 and self.steps >= 1, "num_envs", "num_envs and steps must be >= 1")
        require(self.window_s > 0 and self.command_window_s > 0, "window_s", "windows must be > 0 s")
        require(self.learning_rate > 0, "learning_rate", "must be > 0")
        require(self.prediction_coef >= 0, "prediction_coef", "must be >= 0")


@dataclass
class AssistConfig:
    """Assistive support while training (off by default): a spring-damper on the pelvis that holds it up
    and upright, annealed to nothing (the curriculum of Yu, Turk and Liu 2018, "Learning symmetric and
    low-energy locomotion"). Evaluation, distillation and deploy never apply it."""

    enabled: bool = False
    """Apply the support to the training env (``stages/train/assist.py``)."""
    anneal_iterations: tuple[int, int] = (100, 400)
    """Full support up to the first iteration, none from the second, linear between."""
    advance_episode_s: float | None = None
    """Adaptive pace (None: the linear schedule alone): the level drops by ``level_step`` after an iteration
    whose training episodes lasted at least this long on average (s), and holds otherwise; the
    schedule above stays its ceiling, so the support is gone by its end either way."""
    level_step: float = 0.01
    """Level dropped per iteration under ``advance_episode_s``."""
    cost: float = 0.0
    """Reward charged per second for the help (0: none): ``cost`` x level x (|torque| / ``tilt_kp`` + lift /
    weight), i.e. per radian of held tilt and per body weight of held lift, so the policy learns not to
    lean on the support while it still catches the falls."""
    height: float = 0.68
    """Pelvis height above the terrain under it (m) below which the vertical spring pushes up (the
    standing pose holds the pelvis at 0.76 m, so walking upright gets no lift)."""
    height_kp: float = 3000.0
    """Vertical stiffness (N/m): the robot's weight (~330 N) at 0.11 m below ``height``."""
    height_kd: float = 300.0
    """Vertical damping (N s/m) while the spring acts."""
    max_lift: float = 1.0
    """Cap of the upward force, in units of the robot's weight."""
    tilt_kp: float = 200.0
    """Restoring torque per radian of pelvis tilt (N m/rad), about the world's horizontal axes. Under
    random actions (std 0.5) 100 kept 32 of 32 robots up for 10 s, 50 kept 6, 25 none: the anneal
    passes from held to free over its second half."""
    tilt_kd: float = 3.0
    """Damping of the pelvis's roll and pitch rate (N m s/rad). The pelvis alone is light and the wrench is
    held over the 4 physics steps of a control step, so a stiffer damper rings: at 20 the supported
    robot fell in 0.2 s, at 2-10 none of 32 fell in 10 s under random actions (std 0.5)."""

    def __post_init__(self) -> None:
        a, b = self.anneal_iterations
        require(0 <= a <= b, "anneal_iterations", f"must be 0 <= start <= end, got {self.anneal_iterations}")
        require(min(self.height_kp, self.height_kd, self.tilt_kp, self.tilt_kd) >= 0, "height_kp",
                "gains must be >= 0")
        require(self.max_lift >= 0, "max_lift", "must be >= 0")
        require(self.cost >= 0, "cost", "must be >= 0")
        require(self.advance_episode_s is None or self.advance_episode_s > 0, "advance_episode_s", "must be > 0")
        require(0 < self.level_step <= 1, "level_step", "must be in (0, 1]")


@dataclass
class PhaseConfig:
    """A later training phase (off by default): from ``start_iteration`` on, ``rewards`` replaces those env
    reward weights (``stages/train/phase.py``). The cpu teacher learns its balance under a large alive bonus,
    which then pays a shuffle as well as a walk; the phase lowers it once the balance is there, when the
    mirror joins (distill_eval README, "A walking phase")."""

    start_iteration: int = 0
    """First training iteration of the phase (0: no phase); a resume past it starts in the phase."""
    rewards: dict[str, float] = field(default_factory=dict)
    """``env.rewards`` weights of the phase, by term name; the others keep the run's."""

    def __post_init__(self) -> None:
        require(self.start_iteration >= 0, "start_iteration", f"must be >= 0, got {self.start_iteration}")
        require(self.start_iteration > 0 or not self.rewards, "start_iteration",
                "is 0 (no phase) but phase rewards are set: give the phase's first iteration, or set env.rewards "
                "for the whole run")
        unknown = sorted(set(self.rewards) - set(RewardConfig().weights()))
        require(not unknown, "rewards", f"no reward term named {unknown}")

    @property
    def enabled(self) -> bool:
        """Whether the run has a phase."""
        return self.start_iteration > 0 and bool(self.rewards)


@dataclass
class TrainConfig:
    """The train stage."""

    seed: int = 0
    """Seed of torch and the env."""
    iterations: int = 1000
    """PPO iterations (each: num_steps_per_env x num_envs samples, then one update)."""
    num_steps_per_env: int = 24
    """Rollout length per iteration."""
    save_interval: int = 50
    """Checkpoint every this many iterations (and at the end)."""
    device: str = "cpu"
    """Torch device; under torchrun each rank uses cuda:<LOCAL_RANK>."""
    torch_threads: int = 2
    """Torch intra-op threads of the learner."""
    resume_from: str | None = None
    """A checkpoint under artifacts/ (e.g. artifacts/train/parkourformer/checkpoints/model_300.pt) to continue from."""
    terrain_types: tuple[str, ...] = ()
    """Tile types to train on (empty: all of tiles.parquet)."""
    max_row: int | None = None
    """Highest difficulty row to train on (None: all rows); the curriculum moves within rows 0..max_row."""
    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    symmetry: SymmetryConfig = field(default_factory=SymmetryConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    prediction: PredictionConfig = field(default_factory=PredictionConfig)
    amp: AmpConfig = field(default_factory=AmpConfig)
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)
    warm_start: WarmStartConfig = field(default_factory=WarmStartConfig)
    assist: AssistConfig = field(default_factory=AssistConfig)
    phase: PhaseConfig = field(default_factory=PhaseConfig)

    def __post_init__(self) -> None:
        require(self.iterations >= 1, "iterations", f"must be >= 1, got {self.iterations}")
        require(self.num_steps_per_env >= 3, "num_steps_per_env", "must be >= 3 (2-step prediction targets)")
        require(self.save_interval >= 1, "save_interval", "must be >= 1")
        require(self.torch_threads >= 1, "torch_threads", "must be >= 1")
        require(self.max_row is None or self.max_row >= 0, "max_row", "must be >= 0")
        require(self.model.perception != "height_scan" or not self.env.depth.enabled, "model.perception",
                "height_scan reads the privileged scan instead of depth: set env.depth.enabled: false "
                "(a teacher renders no depth)")
        require(not (self.warm_start.enabled and self.env.gait.reference_clip is not None), "warm_start.enabled",
                "the warm start's labels hold the PD target around the default pose; with env.gait.reference_clip "
                "the action is a residual around the reference cycle")
        require(not self.warm_start.enabled or self.env.action_joints is None, "warm_start.enabled",
                "labels all 29 joints' actions; env.action_joints drives only some: set env.action_joints: null")
        if self.symmetry.enabled and self.env.action_joints is not None:
            from shared.g1 import select_joints  # lazily, as the env config does: shared.g1 loads the URDF
            from stages.train.joint_mirror import action_mirror  # torch-free, as configs must be

            try:
                action_mirror(select_joints(self.env.action_joints))
            except ValueError as e:
                require(False, "symmetry", str(e).removeprefix("symmetry: "))
        max_steps = round(self.env.terminations.episode_length_s / CONTROL_DT)
        require(self.evaluation.steps <= max_steps, "evaluation.steps",
                f"must be <= the episode length ({max_steps} steps), got {self.evaluation.steps}")
        if self.resume_from is not None:
            p = PurePosixPath(self.resume_from)
            require(not p.is_absolute() and ".." not in p.parts and p.parts[:1] == ("artifacts",),
                    "resume_from", f"must be a path under artifacts/, got {self.resume_from!r}")

    def rsl_rl_cfg(self, motion_file: str, device: str) -> dict[str, Any]:
        """The ``train_cfg`` dict of rsl-rl's OnPolicyRunner."""
        amp = to_dict(self.amp)
        amp["motion_file"] = motion_file
        amp["step_dt"] = 0.02  # the env's control step: style weight is per second like the env's rewards
        ppo = to_dict(self.ppo)
        actor_obs = ["policy", "depth"] if self.env.depth.enabled else ["policy"]
        actor_kwargs = dict(self.model.actor_kwargs)
        if self.env.gait.clock:  # o_t carries the gait phase: 98 features a frame
            actor_kwargs["frame_dim"] = policy_obs.obs_dim(gait_clock=True)
        if self.model.perception == "height_scan":
            actor_obs = ["policy", "height_scan"]
            actor_kwargs["scan_shape"] = list(self.env.observations.height_scan.grid_shape)
        return {
            "num_steps_per_env": self.num_steps_per_env,
            "save_interval": self.save_interval,
            "obs_groups": {"actor": actor_obs,
                           "critic": ["critic", "height_scan"], "amp": ["amp"]},
            "algorithm": {"class_name": "stages.train.algorithms.joint_ppo:JointPPO", **ppo,
                          "prediction_cfg": to_dict(self.prediction), "amp_cfg": amp,
                          "symmetry_cfg": self.symmetry.rsl_rl_cfg()},
            "actor": {"class_name": ACTORS[self.model.actor],
                      "distribution_cfg": {"class_name": "GaussianDistribution",
                                           "init_std": self.model.init_noise_std, "std_type": "scalar"}
                      | ({"std_range": (1e-6, self.model.max_noise_std)} if self.model.max_noise_std else {}),
                      **actor_kwargs},
            "critic": {"class_name": "rsl_rl.models:MLPModel", "hidden_dims": list(self.model.critic_hidden_dims),
                       "obs_normalization": True},
            "multi_gpu": None,
            "check_for_nan": True,
        }
