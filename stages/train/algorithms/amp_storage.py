"""rsl-rl's RolloutStorage plus what joint PPO + AMP + prediction needs per step.

Per transition it also keeps the env's ``amp_terminal`` (s_{t+1} before any reset) and, for
predicting actors, the ŝ_{t+1:t+2} of the rollout forward pass (for the style reward). Its
mini-batch generator yields rsl-rl ``Batch`` objects (same shuffling as rsl-rl) that also carry
the prediction targets, their mask and the discriminator's real future frames.
"""

from __future__ import annotations

from collections.abc import Generator

import torch
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

from shared import amp_state
from stages.train.algorithms.prediction_loss import hold_invalid_frames, prediction_targets


class AmpRolloutStorage(RolloutStorage):
    """RolloutStorage ("rl") with next-AMP-state and predicted-state buffers."""

    class Transition(RolloutStorage.Transition):
        """A transition with the AMP extras."""

        def __init__(self) -> None:
            """Empty transition."""
            super().__init__()
            self.next_amp_states: torch.Tensor | None = None
            """[N, 67] extras["amp_terminal"] of this step."""
            self.predicted_states: torch.Tensor | None = None
            """[N, 2, 67] ŝ of the rollout forward pass (predicting actors)."""

    class Batch(RolloutStorage.Batch):
        """A mini-batch with the prediction targets and AMP windows' inputs."""

        def __init__(self, prediction_targets: torch.Tensor | None = None, prediction_mask: torch.Tensor | None = None,
                     real_future: torch.Tensor | None = None, **fields) -> None:
            """rsl-rl fields plus the AMP extras."""
            super().__init__(**fields)
            self.prediction_targets = prediction_targets
            """[B, 2, 67] real s_{t+1}, s_{t+2}."""
            self.prediction_mask = prediction_mask
            """[B, 2] validity of each target frame."""
            self.real_future = real_future
            """[B, 2, 67] real future frames with masked ones held (windows of non-predicting actors)."""

    def __init__(
        self,
        num_envs: int,
        num_transitions_per_env: int,
        obs: TensorDict,
        actions_shape: tuple[int, ...] | list[int],
        amp_group: str,
        state_dim: int = amp_state.AMP_DIM,
        predicted_frames: int = 2,
        device: str = "cpu",
    ) -> None:
        """Allocate the rsl-rl buffers and [T, N, 67] / [T, N, 2, 67] AMP buffers."""
        super().__init__("rl", num_envs, num_transitions_per_env, obs, actions_shape, device)
        if amp_group not in obs.keys():
            raise ValueError(f"AMP storage: observation group '{amp_group}' missing (have {list(obs.keys())})")
        width = obs[amp_group].shape[-1]
        if len(obs[amp_group].shape) != 2 or width % state_dim != 0:
            raise ValueError(
                f"AMP storage: group '{amp_group}' is {tuple(obs[amp_group].shape)}, expected [N, frames * {state_dim}]"
            )
        self.amp_group = amp_group
        self.history_frames = width // state_dim
        """Real AMP frames per observation (8)."""
        self.state_dim = state_dim
        self.predicted_frames = predicted_frames
        self.mask_terminal_frame = False
        """Whether targets also mask an episode's terminal frame (set by JointPPO from its config)."""
        self.next_amp_states = torch.zeros(num_transitions_per_env, num_envs, self.state_dim, device=device)
        self.predicted_states: torch.Tensor | None = None  # allocated on the first predicting transition

    def add_transition(self, transition: RolloutStorage.Transition) -> None:
        """Store the AMP extras at the current step, then the rsl-rl fields."""
        next_amp = getattr(transition, "next_amp_states", None)
        if next_amp is None:
            raise ValueError("AMP storage: transition has no next_amp_states (env extras['amp_terminal'])")
        if self.step < self.num_transitions_per_env:
            self.next_amp_states[self.step].copy_(next_amp)
            predicted = getattr(transition, "predicted_states", None)
            if predicted is not None:
                if self.predicted_states is None:
                    self.predicted_states = torch.zeros(
                        self.num_transitions_per_env, *predicted.shape, device=self.device
                    )
                self.predicted_states[self.step].copy_(predicted)
        super().add_transition(transition)

    def amp_history(self) -> torch.Tensor:
        """Real AMP histories s_{t-7..t} of the rollout [T, N, 8, 67]."""
        return self.observations[self.amp_group].reshape(
            self.num_transitions_per_env, self.num_envs, self.history_frames, self.state_dim
        )

    def targets_and_mask(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Prediction targets [T, N, 2, 67] and mask [T, N, 2] of the stored rollout."""
        return prediction_targets(
            self.next_amp_states, self.dones.squeeze(-1), self.predicted_frames, self.mask_terminal_frame
        )

    def real_future_frames(self, targets: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """[T, N, 2, 67] real future frames, masked ones held at the last valid state."""
        newest = self.amp_history()[:, :, -1]  # [T, N, 67]
        flat = hold_invalid_frames(newest.flatten(0, 1), targets.flatten(0, 1), mask.flatten(0, 1))
        return flat.view_as(targets)

    def mini_batch_generator(self, num_mini_batches: int, num_epochs: int = 8) -> Generator[Batch, None, None]:
        """rsl-rl's shuffled flat mini-batches, each also carrying targets, mask and real future frames."""
        targets, mask = self.targets_and_mask()
        real_future = self.real_future_frames(targets, mask)
        batch_size = self.num_envs * self.num_transitions_per_env
        mini_batch_size = batch_size // num_mini_batches
        indices = torch.randperm(num_mini_batches * mini_batch_size, requires_grad=False, device=self.device)

        observations = self.observations.flatten(0, 1)
        actions = self.actions.flatten(0, 1)
        values = self.values.flatten(0, 1)
        returns = self.returns.flatten(0, 1)
        old_actions_log_prob = self.actions_log_prob.flatten(0, 1)
        advantages = self.advantages.flatten(0, 1)
        old_distribution_params = tuple(p.flatten(0, 1) for p in self.distribution_params)  # type: ignore[union-attr]
        targets, mask, real_future = targets.flatten(0, 1), mask.flatten(0, 1), real_future.flatten(0, 1)

        for _ in range(num_epochs):
            for i in range(num_mini_batches):
                batch_idx = indices[i * mini_batch_size : (i + 1) * mini_batch_size]
                yield AmpRolloutStorage.Batch(
                    observations=observations[batch_idx],
                    actions=actions[batch_idx],
                    values=values[batch_idx],
                    advantages=advantages[batch_idx],
                    returns=returns[batch_idx],
                    old_actions_log_prob=old_actions_log_prob[batch_idx],
                    old_distribution_params=tuple(p[batch_idx] for p in old_distribution_params),
                    prediction_targets=targets[batch_idx],
                    prediction_mask=mask[batch_idx],
                    real_future=real_future[batch_idx],
                )
