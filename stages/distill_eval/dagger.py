"""On-policy DAgger (Robot Parkour Learning's teacher-student recipe) on rsl-rl-lib 5.5.1's ``Distillation``.

Per rollout step, for N envs::

    a_S ~ π_S(o^depth)         [N, 29]   the student acts (sampled, fixed std)
    a_T = μ_T(o^scan)          [N, 29]   the teacher labels the visited state (its mean)
    a   = a_T if u < p else a_S, u ~ U(0, 1) per env   (p: ``TeacherProbSchedule``, annealed to 0)

and per update, over the stored [T, N] states::

    L = loss(μ_S(o_t), a_T,t) + c_pred * L_pred(ŝ_{t+1:t+2}, s_{t+1:t+2})

with the optimiser's rate at ``learning_rate_schedule``'s value for the iteration (piecewise-linear;
constant without one). L_pred is the masked MSE of the student's prediction head against the real
future AMP states of the rollout (``extras["amp_terminal"]``, masked past an episode end:
shared/future_targets.py).

What is subclassed and why: rsl-rl's ``act`` always steps the student (no p mix) and its ``update``
has no hook for a second loss, so both are overridden; construction, storage, optimiser, loading
of a train checkpoint's ``actor_state_dict`` as the teacher, save and the multi-GPU gradient
all-reduce (the prediction head is part of the student) are rsl-rl's.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
import torch.nn as nn
from rsl_rl.algorithms import Distillation
from tensordict import TensorDict

from shared import amp_state
from shared.future_targets import prediction_targets
from stages.distill_eval.distill_config import TeacherProbSchedule


class DAgger(Distillation):
    """rsl-rl Distillation with the teacher-action probability p, the prediction loss and per-terrain gaps."""

    def __init__(self, student: nn.Module, teacher: nn.Module, storage, teacher_prob: dict | None = None,
                 prediction_loss_coef: float = 0.0, seed: int = 0,
                 learning_rate_schedule: list | None = None, **kwargs) -> None:
        super().__init__(student, teacher, storage, **kwargs)
        self.base_learning_rate = float(self.learning_rate)
        self.lr_points = tuple((int(i), float(lr)) for i, lr in learning_rate_schedule or ())
        """[(iteration, lr), ...] piecewise-linear (empty: rsl-rl's constant ``learning_rate``)."""
        self.schedule = TeacherProbSchedule(**(teacher_prob or {}))
        self.prediction_loss_coef = prediction_loss_coef
        self.predicts = prediction_loss_coef > 0 and bool(getattr(student, "predicts_future", False))
        """Whether the auxiliary loss runs (a student without a prediction head gets the action loss alone)."""
        self.iteration = 0
        """Learning iteration of the coming rollout (the runner sets it on resume): p = schedule.at(iteration)."""
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        """Draws of the teacher-acts coin (its own stream: the env's randomness is untouched)."""
        T, N = storage.num_transitions_per_env, storage.num_envs
        self.next_amp = torch.zeros(T, N, amp_state.AMP_DIM, device=self.device)
        """[T, N, AMP_DIM] s_{t+1} of every stored step (before reset), the prediction targets' source."""
        self.terrain_of: Callable[[], torch.Tensor] | None = None
        """Set by the stage: the terrain type id [N] of each env now (for the per-terrain action gap)."""
        self.terrain_names: tuple[str, ...] = ()
        self._gap_sum = torch.zeros(0, device=self.device)
        self._gap_count = torch.zeros(0, device=self.device)
        self.teacher_acted = torch.zeros(0)
        """[N] bool: which envs executed the teacher's action at the last ``act`` (for tests and logs)."""
        self._teacher_steps = 0.0

    @property
    def teacher_prob(self) -> float:
        """p of the current iteration."""
        return self.schedule.at(self.iteration)

    @property
    def scheduled_learning_rate(self) -> float:
        """The optimiser's learning rate for the current iteration's update."""
        if not self.lr_points:
            return self.base_learning_rate
        its, lrs = zip(*self.lr_points, strict=True)
        return float(np.interp(self.iteration, its, lrs))

    def act(self, obs: TensorDict) -> torch.Tensor:
        """Student samples, teacher labels; the executed action is the teacher's with probability p."""
        student_actions = self.student(obs, stochastic_output=True).detach()  # [N, 29]
        student_mean = self.student.output_mean.detach()  # [N, 29]
        teacher_actions = self.teacher(obs).detach()  # [N, 29] the label: the teacher's mean
        n = student_actions.shape[0]
        self.teacher_acted = torch.rand(n, generator=self.generator, device=self.device) < self.teacher_prob  # [N]
        actions = torch.where(self.teacher_acted[:, None], teacher_actions, student_actions)
        self._teacher_steps += float(self.teacher_acted.float().mean())
        self.transition.actions = actions
        self.transition.privileged_actions = teacher_actions
        self.transition.observations = obs
        self._track_gap((student_mean - teacher_actions).pow(2).mean(-1))  # [N]
        return actions

    def process_env_step(self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict) -> None:
        """Keep s_{t+1} (extras["amp_terminal"], the terminal state of an ending episode), then rsl-rl's step."""
        if self.predicts:
            if "amp_terminal" not in extras:
                raise KeyError("DAgger: env extras must contain 'amp_terminal' [N, 67] for the prediction loss")
            self.next_amp[self.storage.step] = extras["amp_terminal"].to(self.device)
        super().process_env_step(obs, rewards, dones, extras)

    def _track_gap(self, gap: torch.Tensor) -> None:
        if self.terrain_of is None:
            return
        ids = self.terrain_of().to(self.device).long()  # [N]
        k = len(self.terrain_names)
        if self._gap_sum.numel() != k or not self._gap_sum.is_inference():
            self._gap_sum, self._gap_count = torch.zeros(k, device=self.device), torch.zeros(k, device=self.device)
        self._gap_sum.index_add_(0, ids, gap)
        self._gap_count.index_add_(0, ids, torch.ones_like(gap))

    def update(self) -> dict[str, float]:
        """Action loss (+ c_pred L_pred) over the stored steps, rsl-rl's gradient accumulation and clipping."""
        self.num_updates += 1
        steps = self.storage.num_transitions_per_env
        lr = self.scheduled_learning_rate
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        self.learning_rate = lr  # rsl-rl's runner logs it (Loss/learning_rate), as PPO's adaptive rate
        if self.predicts:
            targets, mask = prediction_targets(self.next_amp, self.storage.dones.squeeze(-1))  # [T, N, 2, 67], [T, N, 2]
        sums = {"behavior": 0.0, "prediction": 0.0}
        loss, cnt = 0, 0
        for _ in range(self.num_learning_epochs):
            for t, batch in enumerate(self.storage.generator()):
                actions = self.student(batch.observations)  # [N, 29] the mean
                behavior = self.loss_fn(actions, batch.privileged_actions)
                total = behavior
                if self.predicts:
                    err = (self.student.predicted_states - targets[t]).pow(2).mean(-1)  # [N, 2]
                    pred = (err * mask[t]).sum() / mask[t].sum().clamp_min(1.0)
                    total = total + self.prediction_loss_coef * pred
                    sums["prediction"] += pred.item()
                sums["behavior"] += behavior.item()
                loss = loss + total
                cnt += 1
                if cnt % self.gradient_length == 0:
                    self.optimizer.zero_grad()
                    loss.backward()
                    if self.is_multi_gpu:
                        self.reduce_parameters()
                    if self.max_grad_norm:
                        nn.utils.clip_grad_norm_(self.student.parameters(), self.max_grad_norm)
                    self.optimizer.step()
                    loss = 0
        self.student.update_normalization(self.storage.observations.flatten(0, 1))
        self.storage.clear()

        out = {"behavior": sums["behavior"] / cnt, "teacher_prob": self.teacher_prob,
               "teacher_acted_fraction": self._teacher_steps / steps}
        if self.predicts:
            out["prediction"] = sums["prediction"] / cnt
        for i, name in enumerate(self.terrain_names):
            if i < self._gap_count.numel() and self._gap_count[i] > 0:
                out[f"action_gap_{name}"] = float(self._gap_sum[i] / self._gap_count[i])
        # new buffers, not zero_(): these were made in the rollout's inference mode
        self._gap_sum, self._gap_count = torch.zeros_like(self._gap_sum), torch.zeros_like(self._gap_count)
        self._teacher_steps = 0.0
        self.iteration += 1
        return out
