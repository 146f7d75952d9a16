"""The settings of the prediction loss and of the AMP discriminator (``algorithm.prediction_cfg`` and
``algorithm.amp_cfg`` of JointPPO): plain dataclasses without torch, so pipeline.yaml's params are
validated without importing the learner."""

from __future__ import annotations

import re
from dataclasses import dataclass

from shared.config import require
from shared.g1 import JOINT_NAMES


@dataclass
class PredictionConfig:
    """L_pred settings (``algorithm.prediction_cfg``)."""

    loss_coef: float = 0.1
    """c2; 0 is the "w/o supervised signal (MSE)" ablation (L_pred is still logged)."""
    negative_advantage_weight: float = 2.0
    """c2 multiplier for samples with negative advantage (positive ones get 1.0)."""
    mask_terminal_frame: bool = False
    """Also mask the terminal frame of an episode (see prediction_loss)."""
    grad_norm_every: int = 10
    """Every this many updates, measure the actor-gradient norms of the surrogate and of c2 L_pred on the
    first mini-batch (two extra backward passes; 0: never)."""

    def __post_init__(self) -> None:
        require(self.loss_coef >= 0, "loss_coef", "must be >= 0")
        require(self.negative_advantage_weight >= 0, "negative_advantage_weight", "must be >= 0")
        require(self.grad_norm_every >= 0, "grad_norm_every", "must be >= 0")


@dataclass
class AmpConfig:
    """Discriminator and style-reward settings (``algorithm.amp_cfg``)."""

    enabled: bool = True
    """False: no style reward, no generator term and no discriminator step (D is still built, so
    checkpoints keep one layout). For a teacher that DAgger distils: it needs no style, and D's update
    is ~16% of a height-scan MLP iteration (benchmarks/train_iteration.py)."""
    motion_file: str | None = None
    """motions.parquet of motion_retarget (the runner sets it from the stage deps)."""
    frame_dt: float | None = 0.02
    """Expected reference frame spacing (policy dt); None skips the check."""
    clip_column: str = "clip"
    """motions.parquet column naming the clip of each frame."""
    time_column: str = "time"
    """motions.parquet column with the frame time (s)."""
    state_column: str = "amp_state"
    """motions.parquet column with s_t (fixed-size list of 67)."""
    future_frames: int = 2
    """Frames after the 8 real ones in every window (ŝ_{t+1:t+2})."""
    window_future: bool = True
    """Append the future frames to D's windows (ŝ, or the real next states for an actor without a head);
    False: D sees the 8 real states only, its input 8 x features wide ("w/o future prediction")."""
    hidden_dims: tuple[int, ...] = (1024, 512)
    activation: str = "relu"
    learning_rate: float = 1e-4
    weight_decay: float = 3e-4
    grad_penalty_coef: float = 5.0
    """w_gp on reference windows."""
    max_accuracy: float = 1.0
    """D takes its optimiser step on a mini-batch only while its accuracy there is at most this (3D-GAN's
    balance, Wu et al. 2016), so that it cannot run away from the policy and pin the style reward at 0;
    1.0: D always steps."""
    loss_coef: float = 0.05
    """c4: weight of the generator term through ŝ (see module docstring); below c2 so L_pred leads."""
    grad_to_prediction: bool = True
    """Whether the discriminator's gradient reaches the prediction head."""
    style_reward_weight: float = 0.25
    """Style reward weight per second, like the env's reward weights (which it multiplies by dt)."""
    step_dt: float = 0.02
    """Control step the style weight is multiplied by (the env's convention); 1.0 for per-step weights."""
    reference_batch_size: int = 0
    """Reference windows per mini-batch; 0 = the mini-batch size."""
    reward_chunk: int = 16384
    """Windows per discriminator call when scoring a rollout (bounds memory)."""
    exclude_joints: tuple[str, ...] = (r"(left|right)_wrist_yaw_joint",)
    """Joints (full-match regexes) whose position and velocity D does not see: by default the ones the
    reference holds still (motion_retarget's joint_stats.parquet), which would give a policy away."""
    min_std: float = 0.05
    """Floor of the reference std that standardises D's input (rad, or the scaled unit)."""

    def __post_init__(self) -> None:
        require(self.future_frames >= 1, "future_frames", "must be >= 1")
        require(len(self.hidden_dims) >= 1 and all(h > 0 for h in self.hidden_dims), "hidden_dims",
                "must be positive layer sizes")
        require(self.learning_rate > 0, "learning_rate", "must be > 0")
        require(self.weight_decay >= 0, "weight_decay", "must be >= 0")
        require(self.grad_penalty_coef >= 0, "grad_penalty_coef", "must be >= 0")
        require(0.5 < self.max_accuracy <= 1.0, "max_accuracy", f"must be in (0.5, 1], got {self.max_accuracy}")
        require(self.loss_coef >= 0, "loss_coef", "must be >= 0")
        require(self.style_reward_weight >= 0, "style_reward_weight", "must be >= 0")
        require(self.reference_batch_size >= 0, "reference_batch_size", "must be >= 0")
        require(self.reward_chunk > 0, "reward_chunk", "must be > 0")
        require(self.step_dt > 0, "step_dt", "must be > 0")
        require(self.frame_dt is None or self.frame_dt > 0, "frame_dt", "must be > 0")
        require(self.min_std > 0, "min_std", "must be > 0")
        unknown = [p for p in self.exclude_joints if not any(re.fullmatch(p, n) for n in JOINT_NAMES)]
        require(not unknown, "exclude_joints", f"{unknown} match no G1 joint")
