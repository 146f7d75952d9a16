"""Typed params of the distill stage: DAgger from a privileged height-scan teacher into a depth student."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import PurePosixPath
from typing import Any, Literal

from shared.config import require, require_schedule
from shared.sim.config import DepthConfig


@dataclass
class TeacherProbSchedule:
    """p, the probability that the teacher's action is executed instead of the student's (Robot Parkour
    Learning's DAgger mix): linear from ``start`` to ``end`` over ``anneal_iterations``, then ``end``."""

    start: float = 1.0
    end: float = 0.0
    anneal_iterations: int = 100
    """Iterations of the linear anneal (0: ``end`` from the first iteration)."""

    def __post_init__(self) -> None:
        require(0.0 <= self.start <= 1.0 and 0.0 <= self.end <= 1.0, "start",
                f"probabilities must be in [0, 1], got start {self.start}, end {self.end}")
        require(self.anneal_iterations >= 0, "anneal_iterations", "must be >= 0")

    def at(self, iteration: int) -> float:
        """p at a learning iteration (0-based)."""
        if self.anneal_iterations == 0:
            return self.end
        frac = min(max(iteration, 0) / self.anneal_iterations, 1.0)
        return self.start + (self.end - self.start) * frac


@dataclass
class StudentConfig:
    """The depth student: any rsl-rl model class of shared/models (default: the paper's ParkourFormer)."""

    class_name: str = "shared.models.parkourformer:ParkourFormerActor"
    actor_kwargs: dict[str, Any] = field(default_factory=dict)
    """Constructor keys of the student class (as train's model.actor_kwargs)."""
    action_std: float = 0.1
    """Std of the student's sampled actions during rollouts. The action loss trains the mean only, so
    this stays fixed: small, so the visited states are the student's own, with a little exploration."""

    def __post_init__(self) -> None:
        require(":" in self.class_name, "class_name", f"must be 'package.module:Class', got {self.class_name!r}")
        require(self.action_std > 0, "action_std", "must be > 0")


@dataclass
class DistillConfig:
    """The distill stage (on-policy DAgger with rsl-rl-lib's Distillation algorithm)."""

    seed: int = 0
    teacher: str = "artifacts/train/teacher/checkpoints"
    """The teacher: a train checkpoint or a checkpoint folder (its newest); its train_cfg.json one folder up."""
    iterations: int = 200
    """DAgger iterations (each: num_steps_per_env x num_envs labelled states, then one update)."""
    num_steps_per_env: int = 24
    save_interval: int = 50
    num_envs: int = 256
    device: str = "cpu"
    """Torch device; under torchrun each rank uses cuda:<LOCAL_RANK>."""
    torch_threads: int = 2
    resume_from: str | None = None
    """A student checkpoint under artifacts/ (e.g. artifacts/distill/checkpoints/model_100.pt) to continue from."""
    loss: Literal["mse", "huber"] = "mse"
    """Action loss of student mean vs teacher mean."""
    learning_rate: float = 1e-3
    learning_rate_schedule: tuple[tuple[int, float], ...] | None = None
    """[[iteration, lr], ...]: the optimiser's learning rate by DAgger iteration, piecewise-linear and held
    beyond its first and last points (none: ``learning_rate`` throughout). E.g. [[200, 1e-3], [300, 1e-4]]
    lowers the step size over the last 100 iterations, so the final student is not one sample of a swing."""
    num_learning_epochs: int = 1
    gradient_length: int = 4
    """Rollout steps (each [num_envs] states) per optimiser step; must divide epochs x num_steps_per_env.
    The cpu profile takes 1: the same work per iteration, 4x the optimiser steps, and a behaviour loss at
    150 iterations that 4 reached at ~250 (stages/distill_eval/README.md)."""
    max_grad_norm: float = 1.0
    prediction_loss_coef: float = 0.1
    """Weight of the auxiliary loss of the student's prediction head against the real future AMP states
    (0: off); keeps ŝ_{t+1:t+2} trained, which ParkourFormer feeds to its action head."""
    teacher_prob: TeacherProbSchedule = field(default_factory=TeacherProbSchedule)
    student: StudentConfig = field(default_factory=StudentConfig)
    depth: DepthConfig = field(default_factory=DepthConfig)
    """The student's camera: the default is training's (the same DepthCamera and noise models, one pipeline)."""

    def __post_init__(self) -> None:
        require(self.iterations >= 1, "iterations", f"must be >= 1, got {self.iterations}")
        require(self.num_steps_per_env >= 3, "num_steps_per_env", "must be >= 3 (2-step prediction targets)")
        require(self.save_interval >= 1, "save_interval", "must be >= 1")
        require(self.num_envs >= 1, "num_envs", "must be >= 1")
        require(self.learning_rate > 0, "learning_rate", "must be > 0")
        if self.learning_rate_schedule is not None:  # the typed build has made it ((int, float), ...)
            require_schedule(self.learning_rate_schedule, "learning_rate_schedule", "lr")
        require(self.num_learning_epochs >= 1, "num_learning_epochs", "must be >= 1")
        require(self.gradient_length >= 1 and (self.num_learning_epochs * self.num_steps_per_env)
                % self.gradient_length == 0, "gradient_length",
                f"must divide num_learning_epochs x num_steps_per_env "
                f"({self.num_learning_epochs * self.num_steps_per_env}), got {self.gradient_length}")
        require(self.prediction_loss_coef >= 0, "prediction_loss_coef", "must be >= 0")
        require(self.depth.enabled, "depth.enabled", "the student sees depth: must be true")
        for key in ("teacher", "resume_from"):
            v = getattr(self, key)
            if v is not None:
                p = PurePosixPath(v)
                require(not p.is_absolute() and ".." not in p.parts and p.parts[:1] == ("artifacts",), key,
                        f"must be a path under artifacts/, got {v!r}")
