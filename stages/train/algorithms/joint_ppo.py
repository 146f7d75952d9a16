"""Joint PPO + AMP + future prediction (paper Sec. 3.2-3.3) as a subclass of rsl-rl-lib's PPO.

rsl-rl's ``OnPolicyRunner`` is kept: point ``algorithm.class_name`` at
``stages.train.algorithms.joint_ppo:JointPPO`` and the runner calls our ``construct_algorithm``,
``act``, ``process_env_step``, ``compute_returns`` and ``update``.

Losses. The paper's total

    L = L_ppo + c1 L_value + c2 L_pred - c3 H - c4 L_AMP

is optimised as follows:

- actor + critic (θ, φ), rsl-rl's optimiser: L_ppo + c1 L_value - c3 H + c2 L_pred, with c2
  per sample = ``prediction_cfg.loss_coef`` x (``negative_advantage_weight`` if A < 0 else 1.0);
- discriminator (ψ), its own AdamW (lr 1e-4, wd 3e-4): L_AMP, least squares (+1 reference,
  -1 policy) plus the gradient penalty on reference windows. A constant c4 in front of L_AMP would
  only rescale ψ's gradient, which Adam undoes, so ψ descends L_AMP itself;
- θ's side of "- c4 L_AMP" (switch ``amp_cfg.grad_to_prediction``, on by default): the discriminator
  gradient reaches the prediction head through ŝ in the policy window, as the bounded least-squares
  generator term c4 E[(D([s_{t-7..t}; ŝ]) - 1)^2] (D's weights are not updated by it). Literal
  maximisation of D's loss would be unbounded in ŝ; the LS generator form pushes ŝ onto the
  reference motion manifold, which is what the paper appends ŝ to the discriminator input for
  ("rather than relying solely on the supervised loss"). Off: ŝ is detached in every window and is
  shaped only by L_pred (and by PPO through the action head).

Rewards. After each rollout the style reward r = max(0, 1 - 0.25 (D(s̃) - 1)^2) of every step's
policy window is added to the task reward as ``amp_cfg.style_reward_weight * amp_cfg.step_dt * r``
(R_total = R_task + R_AMP; the weight is per second, like the env's reward weights), before GAE. Predicting actors' windows use the ŝ of the rollout forward pass; actors with
no prediction head (Table 1 baselines) use the real next two states of the rollout instead (frames
past an episode/rollout end hold the last valid state, and such windows are left out of D's loss).

``amp_cfg.enabled`` false drops the style reward, the generator term and D's loss and step (a teacher
for distillation needs no style); D is still built, so checkpoints keep one layout.

Symmetry (``symmetry_cfg``, rsl-rl's ``Symmetry`` with ``stages.train.symmetry:augment``): every
mini-batch gains its left-right mirror for the surrogate and the value loss, and/or the mirror loss
|pi(M o) - M pi(o)|^2 on the mean action; L_pred, the generator term and D use the rollout's own
samples only. With augmentation the observation normalisers also see the mirrored rollout. The mirror
joins from update ``symmetry_start`` on (``num_updates`` counts training iterations, resumes included).

Multi-GPU (torchrun, rsl-rl's ``multi_gpu_cfg``): actor, critic and discriminator gradients are
all-reduced in rsl-rl's buckets every mini-batch (the prediction head is part of the actor);
``broadcast_parameters`` also broadcasts the discriminator.
"""

from __future__ import annotations

import re
from collections import defaultdict
from collections.abc import Callable
from itertools import chain

import torch
import torch.nn as nn
from rsl_rl.algorithms import PPO
from rsl_rl.env import VecEnv
from rsl_rl.extensions import resolve_symmetry_config
from rsl_rl.utils import reduce_gradients_in_buckets, resolve_class, resolve_obs_groups
from tensordict import TensorDict

from shared import amp_state
from shared.config import build
from shared.g1 import JOINT_NAMES
from stages.train.algorithms.amp_storage import AmpRolloutStorage
from stages.train.algorithms.discriminator import AmpDiscriminator
from stages.train.algorithms.prediction_loss import prediction_loss
from stages.train.algorithms.reference_motions import ReferenceMotions, load_reference_motions
from stages.train.objectives import AmpConfig, PredictionConfig


def amp_features(exclude_joints: tuple[str, ...]) -> torch.Tensor:
    """[67] bool mask of the AMP state parts the discriminator sees (joint pos/vel of excluded joints off)."""
    keep = torch.ones(amp_state.AMP_DIM, dtype=torch.bool)
    for j, name in enumerate(JOINT_NAMES):
        if any(re.fullmatch(p, name) for p in exclude_joints):
            keep[amp_state.SLICES["joint_pos"].start + j] = False
            keep[amp_state.SLICES["joint_vel"].start + j] = False
    return keep


def crosses_reset(history: torch.Tensor) -> torch.Tensor:
    """[...] bool for AMP histories [..., 8, 67] that reach back past an episode start.

    A reset fills the history with copies of its first frame, so until they scroll out its two
    oldest frames are identical; real consecutive frames never are (a giveaway D would learn).
    """
    return (history[..., 0, :] == history[..., 1, :]).all(dim=-1)


class JointPPO(PPO):
    """rsl-rl PPO with the future-prediction loss and an AMP discriminator with its own optimiser."""

    def __init__(
        self,
        actor: nn.Module,
        critic: nn.Module,
        storage: AmpRolloutStorage,
        prediction_cfg: dict | PredictionConfig | None = None,
        amp_cfg: dict | AmpConfig | None = None,
        reference_motions: ReferenceMotions | None = None,
        symmetry_start: int = 0,
        **ppo_kwargs,
    ) -> None:
        """rsl-rl PPO kwargs plus ``prediction_cfg`` / ``amp_cfg`` (validated), optional in-memory motions and
        the first update with the mirror (``symmetry_start``)."""
        if symmetry_start < 0:
            raise ValueError(f"JointPPO: symmetry_start must be >= 0, got {symmetry_start}")
        self.symmetry_start = int(symmetry_start)
        """The update (training iteration) from which ``symmetry_cfg`` takes part; before it, plain PPO."""
        if ppo_kwargs.get("rnd_cfg"):
            raise ValueError("JointPPO: rnd_cfg is not supported")
        if getattr(actor, "is_recurrent", False) or getattr(critic, "is_recurrent", False):
            raise ValueError("JointPPO: recurrent models are not supported (the policy history is explicit)")
        if not isinstance(storage, AmpRolloutStorage):
            raise TypeError("JointPPO: storage must be an AmpRolloutStorage (use JointPPO.construct_algorithm)")
        super().__init__(actor, critic, storage, **ppo_kwargs)
        self.transition = AmpRolloutStorage.Transition()
        self.prediction_cfg = self._build(PredictionConfig, prediction_cfg, "algorithm.prediction_cfg")
        self.amp_cfg = self._build(AmpConfig, amp_cfg, "algorithm.amp_cfg")
        self.predicts = bool(getattr(actor, "predicts_future", False))
        """Whether the actor has a prediction head (ParkourFormer) or not (baselines)."""
        if self.predicts and getattr(actor, "predicted_frames", self.amp_cfg.future_frames) != self.amp_cfg.future_frames:
            raise ValueError(
                f"JointPPO: actor predicts {actor.predicted_frames} frames, amp_cfg.future_frames is "
                f"{self.amp_cfg.future_frames}"
            )
        if storage.predicted_frames != self.amp_cfg.future_frames:
            raise ValueError("JointPPO: storage.predicted_frames differs from amp_cfg.future_frames")
        storage.mask_terminal_frame = self.prediction_cfg.mask_terminal_frame

        # Reference motions and the discriminator.
        window = storage.history_frames + (self.amp_cfg.future_frames if self.amp_cfg.window_future else 0)
        if reference_motions is None:
            if self.amp_cfg.motion_file is None:
                raise ValueError("algorithm.amp_cfg.motion_file: required (path of motions.parquet)")
            reference_motions = load_reference_motions(
                self.amp_cfg.motion_file, window, self.amp_cfg.frame_dt, clip_column=self.amp_cfg.clip_column,
                time_column=self.amp_cfg.time_column, state_column=self.amp_cfg.state_column,
            )
        if reference_motions.window != window:
            raise ValueError(f"JointPPO: reference windows have {reference_motions.window} frames, need {window}")
        self.reference = reference_motions.to(self.device)
        # The std floor: a near-constant reference dimension must not blow policy windows up to huge inputs.
        mean, std = self.reference.frame_mean_std(min_std=self.amp_cfg.min_std)
        self.discriminator = AmpDiscriminator(
            window, storage.state_dim, self.amp_cfg.hidden_dims, self.amp_cfg.activation, mean, std,
            amp_features(self.amp_cfg.exclude_joints),
        ).to(self.device)
        self.prediction_scale = std
        """[67] reference std (floored): L_pred is measured in it, so c2 weighs every feature alike."""
        self.disc_optimizer = torch.optim.AdamW(
            self.discriminator.parameters(), lr=self.amp_cfg.learning_rate, weight_decay=self.amp_cfg.weight_decay
        )
        self.style_reward_mean = 0.0
        """Mean style reward of the last rollout (logged)."""
        self.grad_norms: dict[str, float] = {}
        """Last measured actor-gradient norms of the surrogate and of c2 L_pred (``grad_norm_every``)."""
        self.num_updates = 0
        """Calls of ``update`` so far (the runner sets it to the iteration a resume continues from)."""
        self.iteration_hooks: list[Callable[[int], None]] = []
        """Called in order after each update with the iteration the next rollout belongs to
        (``stages/train/phase.py``, ``stages/train/noise_cap.py``)."""
        self.last_losses: dict[str, float] = {}
        """Loss dict of the last ``update`` (for a stage's metrics table; rsl-rl's logger gets it too)."""

    @staticmethod
    def _build(cls, value, where: str):
        if isinstance(value, cls):
            return value
        return build(cls, value or {}, where)

    # ----------------------------------------------------------------- rollout
    def act(self, obs: TensorDict) -> torch.Tensor:
        """rsl-rl act, plus ŝ of this forward pass for the style reward."""
        actions = super().act(obs)
        if self.predicts:
            self.transition.predicted_states = self.actor.predicted_states.detach()  # type: ignore[union-attr]
        return actions

    def process_env_step(
        self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict
    ) -> None:
        """Record extras["amp_terminal"] (s_{t+1} before reset), then rsl-rl's step bookkeeping."""
        if "amp_terminal" not in extras:
            raise KeyError("JointPPO: env extras must contain 'amp_terminal' [N, 67] (train env contract)")
        next_amp = extras["amp_terminal"].to(self.device)
        expected = (self.storage.num_envs, self.storage.state_dim)
        if tuple(next_amp.shape) != expected:
            raise ValueError(f"JointPPO: extras['amp_terminal'] is {tuple(next_amp.shape)}, expected {expected}")
        self.transition.next_amp_states = next_amp
        super().process_env_step(obs, rewards, dones, extras)

    def compute_returns(self, obs: TensorDict) -> None:
        """Add the style reward of every stored step, then rsl-rl's GAE."""
        if self.amp_cfg.enabled:
            with torch.no_grad():
                style = self.rollout_style_reward()  # [T, N]
            self.style_reward_mean = float(style.mean())
            self.storage.rewards += self.amp_cfg.style_reward_weight * self.amp_cfg.step_dt * style.unsqueeze(-1)
        super().compute_returns(obs)

    def rollout_style_reward(self) -> torch.Tensor:
        """Style reward [T, N] of the stored rollout's policy windows."""
        st: AmpRolloutStorage = self.storage  # type: ignore[assignment]
        history = st.amp_history()  # [T, N, 8, 67]
        if not self.amp_cfg.window_future:
            future = history[:, :, :0]
        elif self.predicts:
            if st.predicted_states is None:
                raise RuntimeError("JointPPO: no predicted states stored for this rollout")
            future = st.predicted_states
        else:
            future = st.real_future_frames(*st.targets_and_mask())
        windows = torch.cat([history, future], dim=2).flatten(0, 1)  # [T*N, 10, 67]
        rewards = torch.cat([self.discriminator.style_reward(chunk) for chunk in windows.split(self.amp_cfg.reward_chunk)])
        # A window reaching back past a reset is not a motion D has judged (it never trains on them): no style reward.
        rewards = torch.where(crosses_reset(windows[:, : st.history_frames]), torch.zeros_like(rewards), rewards)
        return rewards.view(st.num_transitions_per_env, st.num_envs)

    # ----------------------------------------------------------------- update
    def update(self) -> dict[str, float]:
        """PPO epochs over the rollout with L_pred, the generator term and one discriminator step per mini-batch."""
        sums: dict[str, float] = defaultdict(float)
        logged_symmetry: float | None = None
        st: AmpRolloutStorage = self.storage  # type: ignore[assignment]
        pc, ac = self.prediction_cfg, self.amp_cfg
        generator = st.mini_batch_generator(self.num_mini_batches, self.num_learning_epochs)
        num_updates = 0
        mirror = self.symmetry if self.num_updates >= self.symmetry_start else None

        for batch in generator:
            batch_size = batch.observations.batch_size[0]  # B: the rollout's own samples
            if self.normalize_advantage_per_mini_batch:
                with torch.no_grad():
                    batch.advantages = (batch.advantages - batch.advantages.mean()) / (batch.advantages.std() + 1e-8)
            if mirror:
                # rsl-rl's mirror augmentation: observations/actions [2B], the rest repeated. The surrogate and
                # the value loss see both halves; the prediction loss, D and the KL see the rollout's B only
                # (predictions of mirrored states have no mirrored targets stored).
                mirror.augment_batch(batch, batch_size)

            with torch.amp.autocast(  # type: ignore[attr-defined]
                device_type=torch.device(self.device).type, enabled=self.use_mixed_precision, dtype=torch.bfloat16
            ):
                self.actor(batch.observations, stochastic_output=True)
                actions_log_prob = self.actor.get_output_log_prob(batch.actions)
                values = self.critic(batch.observations)
                distribution_params = tuple(p[:batch_size] for p in self.actor.output_distribution_params)
                entropy = self.actor.output_entropy[:batch_size]
                predicted = self.actor.predicted_states[:batch_size] if self.predicts else None

                if self.desired_kl is not None and self.schedule == "adaptive":
                    self._adapt_learning_rate(batch.old_distribution_params, distribution_params)

                ratio = torch.exp(actions_log_prob - torch.squeeze(batch.old_actions_log_prob))
                advantages = torch.squeeze(batch.advantages)
                surrogate = -advantages * ratio
                surrogate_clipped = -advantages * torch.clamp(ratio, 1.0 - self.clip_param, 1.0 + self.clip_param)
                surrogate_loss = torch.max(surrogate, surrogate_clipped).mean()
                if self.use_clipped_value_loss:
                    value_clipped = batch.values + (values - batch.values).clamp(-self.clip_param, self.clip_param)
                    value_loss = torch.max(
                        (values - batch.returns).pow(2), (value_clipped - batch.returns).pow(2)
                    ).mean()
                else:
                    value_loss = (batch.returns - values).pow(2).mean()
                loss = surrogate_loss + self.value_loss_coef * value_loss - self.entropy_coef * entropy.mean()
                symmetry_loss = None
                if mirror and mirror.use_mirror_loss:  # |pi(M o) - M pi(o)|^2 of the mean action
                    symmetry_loss = mirror.compute_loss(self.actor, batch, batch_size)
                    loss = loss + mirror.mirror_loss_coeff * symmetry_loss
                elif mirror and num_updates == 0:
                    # Logged only: once per update and without a graph. rsl-rl's compute_loss runs a full [2B]
                    # actor pass with autograd every mini-batch, which more than doubled a small actor's forward
                    # time (benchmarks/train_iteration.py with symmetry.augmentation).
                    with torch.no_grad():
                        logged_symmetry = mirror.compute_loss(self.actor, batch, batch_size).item()

            # Prediction loss and AMP in float32 (the gradient penalty needs a double backward).
            history = batch.observations[st.amp_group][:batch_size].reshape(batch_size, st.history_frames, st.state_dim)
            if predicted is not None:
                predicted = predicted.float()
                pred_loss = prediction_loss(
                    predicted, batch.prediction_targets, batch.prediction_mask, batch.advantages[:batch_size],
                    pc.negative_advantage_weight, self.prediction_scale,
                )
                if pc.loss_coef > 0:
                    loss = loss + pc.loss_coef * pred_loss
                future, window_weights = predicted.detach(), None
            else:
                pred_loss = None
                future = batch.real_future
                window_weights = batch.prediction_mask.prod(dim=-1)  # windows made only of real frames
            amp = None
            if ac.enabled:
                if not ac.window_future:  # D on the 8 real states alone
                    future, window_weights = future[:, :0], None
                policy_windows = torch.cat([history, future], dim=1)  # [B, 10, 67] ([B, 8, 67] without the future)
                real = (~crosses_reset(history)).float()  # windows past a reset teach D nothing about motion
                window_weights = real if window_weights is None else window_weights * real
                reference = self.reference.sample(ac.reference_batch_size or batch_size)
                amp = self.discriminator.loss(reference, policy_windows, ac.grad_penalty_coef, window_weights)
            if pred_loss is not None and num_updates == 0 and pc.grad_norm_every and \
                    self.num_updates % pc.grad_norm_every == 0:
                self.grad_norms = self._grad_norms(surrogate_loss, pc.loss_coef * pred_loss)
            generator_loss = None
            if amp is not None and predicted is not None and ac.window_future and ac.grad_to_prediction and \
                    ac.loss_coef > 0:
                generator_loss = self.discriminator.generator_loss(torch.cat([history, predicted], dim=1))
                loss = loss + ac.loss_coef * generator_loss

            self.optimizer.zero_grad()
            loss.backward()
            # The generator term also left gradients on D: clear them before D's own loss.
            self.disc_optimizer.zero_grad()
            if amp is not None:
                amp["loss"].backward()
            if self.is_multi_gpu:
                self.reduce_parameters()
            nn.utils.clip_grad_norm_(self.actor.parameters(), self.max_grad_norm)
            nn.utils.clip_grad_norm_(self.critic.parameters(), self.max_grad_norm)
            disc_steps = False
            if amp is not None:
                nn.utils.clip_grad_norm_(self.discriminator.parameters(), self.max_grad_norm)
                disc_steps = ac.max_accuracy >= 1.0 or self._mean_over_gpus(amp["accuracy"]) <= ac.max_accuracy
            self.optimizer.step()
            if disc_steps:
                self.disc_optimizer.step()

            num_updates += 1
            sums["surrogate"] += surrogate_loss.item()
            sums["value"] += value_loss.item()
            sums["entropy"] += entropy.mean().item()
            if amp is not None:
                sums["amp"] += amp["loss"].item()
                sums["amp_grad_penalty"] += amp["grad_penalty"].item()
                sums["disc_reference"] += amp["d_reference"].item()
                sums["disc_policy"] += amp["d_policy"].item()
                sums["disc_accuracy"] += amp["accuracy"].item()
            sums["disc_step_fraction"] += float(disc_steps)
            sums["prediction_valid_fraction"] += batch.prediction_mask.mean().item()
            if pred_loss is not None:
                sums["prediction"] += pred_loss.item()
            if generator_loss is not None:
                sums["prediction_generator"] += generator_loss.item()
            if symmetry_loss is not None:
                sums["symmetry"] += symmetry_loss.item()

        obs = st.observations.flatten(0, 1)
        if mirror and mirror.use_data_augmentation:
            obs, _ = mirror.data_augmentation_func(env=mirror.env, obs=obs, actions=None)
        self.actor.update_normalization(obs)
        self.critic.update_normalization(obs)
        st.clear()
        self.num_updates += 1
        for hook in self.iteration_hooks:
            hook(self.num_updates)
        losses = {key: value / max(num_updates, 1) for key, value in sums.items()}
        if logged_symmetry is not None:
            losses["symmetry"] = logged_symmetry  # the first mini-batch's (see above)
        losses["style_reward"] = self.style_reward_mean
        losses |= self.grad_norms
        self.last_losses = dict(losses)
        return losses

    def _mean_over_gpus(self, x: torch.Tensor) -> float:
        """A scalar's mean over the ranks (the rank itself on one GPU): every rank takes the same D step."""
        if not self.is_multi_gpu:
            return float(x)
        x = x.detach().clone()
        torch.distributed.all_reduce(x)
        return float(x) / self.gpu_world_size

    def _grad_norms(self, surrogate: torch.Tensor, prediction: torch.Tensor) -> dict[str, float]:
        """Actor-gradient norms of the surrogate and of c2 L_pred (graph kept for the real backward)."""
        params = [p for p in self.actor.parameters() if p.requires_grad]
        out = {}
        for name, term in (("grad_norm_surrogate", surrogate), ("grad_norm_prediction", prediction)):
            grads = torch.autograd.grad(term, params, retain_graph=True, allow_unused=True)
            out[name] = float(torch.sqrt(sum((g.detach() ** 2).sum() for g in grads if g is not None)))
        return out

    def _adapt_learning_rate(self, old_params: tuple[torch.Tensor, ...], new_params: tuple[torch.Tensor, ...]) -> None:
        """rsl-rl's KL-adaptive learning rate (identical rule, shared across GPUs)."""
        with torch.inference_mode():
            kl_mean = torch.mean(self.actor.get_kl_divergence(old_params, new_params))
            if self.is_multi_gpu:
                torch.distributed.all_reduce(kl_mean, op=torch.distributed.ReduceOp.SUM)
                kl_mean /= self.gpu_world_size
            if self.gpu_global_rank == 0:
                if kl_mean > self.desired_kl * 2.0:
                    self.learning_rate = max(1e-5, self.learning_rate / 1.5)
                elif kl_mean < self.desired_kl / 2.0 and kl_mean > 0.0:
                    self.learning_rate = min(1e-2, self.learning_rate * 1.5)
            if self.is_multi_gpu:
                lr_tensor = torch.tensor(self.learning_rate, device=self.device)
                torch.distributed.broadcast(lr_tensor, src=0)
                self.learning_rate = lr_tensor.item()
            for param_group in self.optimizer.param_groups:
                param_group["lr"] = self.learning_rate

    # ----------------------------------------------------------------- modes, checkpoints, multi-GPU
    def train_mode(self) -> None:
        """Train mode for actor, critic and discriminator."""
        super().train_mode()
        self.discriminator.train()

    def eval_mode(self) -> None:
        """Eval mode for actor, critic and discriminator."""
        super().eval_mode()
        self.discriminator.eval()

    def save(self) -> dict:
        """rsl-rl's dict plus the discriminator and its optimiser (tensors only: loads with weights_only=True)."""
        saved = super().save()
        saved["discriminator_state_dict"] = self.discriminator.state_dict()
        saved["discriminator_optimizer_state_dict"] = self.disc_optimizer.state_dict()
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        """rsl-rl's load plus the discriminator (load_cfg key "discriminator"; all when load_cfg is None)."""
        load_iteration = super().load(loaded_dict, load_cfg, strict)
        if load_cfg is None or load_cfg.get("discriminator"):
            if "discriminator_state_dict" not in loaded_dict:
                raise KeyError("JointPPO.load: checkpoint has no discriminator_state_dict")
            self.discriminator.load_state_dict(loaded_dict["discriminator_state_dict"], strict=strict)
            if load_cfg is None or load_cfg.get("optimizer"):
                self.disc_optimizer.load_state_dict(loaded_dict["discriminator_optimizer_state_dict"])
        return load_iteration

    def broadcast_parameters(self) -> None:
        """Broadcast actor, critic and discriminator from rank 0."""
        super().broadcast_parameters()
        for tensor in self.discriminator.state_dict().values():
            torch.distributed.broadcast(tensor, src=0)

    def reduce_parameters(self) -> None:
        """All-reduce (average) actor, critic and discriminator gradients in rsl-rl's buckets."""
        params = chain(self.actor.parameters(), self.critic.parameters(), self.discriminator.parameters())
        reduce_gradients_in_buckets(params, self.gpu_world_size, self.grad_reduce_bucket_mb)

    # ----------------------------------------------------------------- construction by the runner
    @staticmethod
    def construct_algorithm(obs: TensorDict, env: VecEnv, cfg: dict, device: str) -> JointPPO:
        """rsl-rl's construction with an AmpRolloutStorage and the "amp" observation set."""
        alg_class, alg_cfg = resolve_class(cfg["algorithm"])
        actor_class, actor_cfg = resolve_class(cfg["actor"])
        critic_class, critic_cfg = resolve_class(cfg["critic"])
        cfg["obs_groups"] = resolve_obs_groups(obs, cfg["obs_groups"], ["actor", "critic", "amp"])
        amp_groups = cfg["obs_groups"]["amp"]
        if len(amp_groups) != 1:
            raise ValueError(f"obs_groups['amp']: exactly one group of AMP histories, got {amp_groups}")
        if alg_cfg.get("rnd_cfg") is not None:
            raise ValueError("algorithm.rnd_cfg: not supported by JointPPO")
        alg_cfg.pop("rnd_cfg", None)
        alg_cfg = resolve_symmetry_config(alg_cfg, env)  # hands the env to the mirror function
        if alg_cfg.get("symmetry_cfg"):  # our key, not rsl-rl's Symmetry's: JointPPO gates the mirror by it
            sym = dict(alg_cfg["symmetry_cfg"])
            alg_cfg["symmetry_start"] = int(sym.pop("start_iteration", 0))
            alg_cfg["symmetry_cfg"] = sym

        if alg_cfg.pop("share_cnn_encoders", None):
            raise ValueError("algorithm.share_cnn_encoders: not supported (the actors own their depth encoder)")
        actor = actor_class(obs, cfg["obs_groups"], "actor", env.num_actions, **actor_cfg).to(device)
        critic = critic_class(obs, cfg["obs_groups"], "critic", 1, **critic_cfg).to(device)

        amp_cfg = build(AmpConfig, alg_cfg.get("amp_cfg") or {}, "algorithm.amp_cfg")
        prediction_cfg = build(PredictionConfig, alg_cfg.get("prediction_cfg") or {}, "algorithm.prediction_cfg")
        alg_cfg["amp_cfg"], alg_cfg["prediction_cfg"] = amp_cfg, prediction_cfg
        storage = AmpRolloutStorage(
            env.num_envs, cfg["num_steps_per_env"], obs, [env.num_actions], amp_groups[0],
            state_dim=amp_state.AMP_DIM, predicted_frames=amp_cfg.future_frames, device=device,
        )
        alg: JointPPO = alg_class(actor, critic, storage, device=device, **alg_cfg,
                                  multi_gpu_cfg=cfg.get("multi_gpu"))
        alg.compile(cfg.get("torch_compile_mode"))
        return alg
