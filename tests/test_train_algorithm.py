"""Joint PPO + AMP + future prediction on rsl-rl-lib (stages/train/algorithms)."""

from __future__ import annotations

import os
import types
import unittest.mock

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch
import torch.multiprocessing as mp
from rsl_rl.models import MLPModel
from tensordict import TensorDict

from shared import amp_state
from shared.config import ConfigError, build
from shared.models import ParkourFormerActor
from stages.train.algorithms import (
    AmpDiscriminator,
    AmpRolloutStorage,
    JointPPO,
    load_reference_motions,
    prediction_loss,
    prediction_targets,
    style_reward,
)
from stages.train.algorithms.joint_ppo import AmpConfig

torch.set_num_threads(1)

JOINT_AMPLITUDE = np.linspace(0.05, 0.6, 29)
"""Per-joint amplitude of the synthetic reference gait: joints are told apart by it."""


def motions_table(clips: int = 4, frames: int = 40, dt: float = 0.02, seed: int = 0) -> pa.Table:
    """A motions.parquet-shaped table of smooth periodic clips (random phase per clip and joint)."""
    rng = np.random.default_rng(seed)
    clip_ids, times, states = [], [], []
    for c in range(clips):
        t = np.arange(frames) * dt
        phase = rng.uniform(0, 2 * np.pi, 29)
        q = JOINT_AMPLITUDE * np.sin(2 * np.pi * 1.5 * t[:, None] + phase)
        qd = JOINT_AMPLITUDE * 2 * np.pi * 1.5 * np.cos(2 * np.pi * 1.5 * t[:, None] + phase)
        g = np.tile([0.0, 0.0, -1.0], (frames, 1))
        v = np.tile([0.6, 0.0, 0.0], (frames, 1)) + 0.05 * np.sin(2 * np.pi * 3.0 * t)[:, None]
        w = np.zeros((frames, 3))
        clip_ids += [f"clip_{c}"] * frames
        times += list(t)
        states += amp_state.amp_state(g, q, qd, v, w).astype(np.float32).tolist()
    return pa.table({
        "clip": clip_ids,
        "time": times,
        "amp_state": pa.array(states, type=pa.list_(pa.float32(), amp_state.AMP_DIM)),
    })


def shuffle_joints(windows: torch.Tensor, perm: torch.Tensor) -> torch.Tensor:
    """Permute joint positions and velocities (same permutation) inside AMP windows [B, T, 67]."""
    out = windows.clone()
    for name in ("joint_pos", "joint_vel"):
        s = amp_state.SLICES[name]
        out[..., s] = windows[..., s][..., perm]
    return out


# ------------------------------------------------------------------ reference motions
def test_reference_windows_stay_inside_one_clip(tmp_path):
    # Encode (clip, frame) in the state so every sampled window can be checked.
    rows = {"clip": [], "time": [], "amp_state": []}
    for clip, frames in (("a", 12), ("b", 5), ("c", 30)):  # "b" is shorter than a window
        for i in range(frames):
            state = np.zeros(67, dtype=np.float32)
            state[0], state[1] = ord(clip), i
            rows["clip"].append(clip)
            rows["time"].append(i * 0.02)
            rows["amp_state"].append(state.tolist())
    order = np.random.default_rng(0).permutation(len(rows["time"]))  # rows arrive unsorted
    table = pa.table({k: [v[i] for i in order] for k, v in rows.items()})
    path = tmp_path / "motions.parquet"
    pq.write_table(table, path)
    ref = load_reference_motions(path, window=10, frame_dt=0.02)
    assert ref.num_clips == 2 and ref.num_windows == (12 - 9) + (30 - 9)
    windows = ref.sample(2000, generator=torch.Generator().manual_seed(0))
    assert windows.shape == (2000, 10, 67)
    assert bool((windows[:, :, 0] == windows[:, :1, 0]).all())  # one clip per window
    assert bool((windows[:, 1:, 1] - windows[:, :-1, 1] == 1).all())  # consecutive frames
    assert set(windows[:, 0, 0].unique().tolist()) == {ord("a"), ord("c")}


def test_reference_motions_reject_bad_tables(tmp_path):
    good = motions_table(clips=1, frames=12)
    with pytest.raises(ValueError, match="missing column 'clip'"):
        load_reference_motions(good.drop_columns(["clip"]))
    other_scale = good.replace_schema_metadata({"joint_vel_scale": "0.1"})
    with pytest.raises(ValueError, match="joint_vel_scale 0.1 differs"):
        load_reference_motions(other_scale)
    swapped = good.replace_schema_metadata({"amp_layout": '[["joint_pos", 29], ["projected_gravity", 3], '
                                                          '["joint_vel", 29], ["base_lin_vel", 3], ["base_ang_vel", 3]]'})
    with pytest.raises(ValueError, match="amp_layout"):
        load_reference_motions(swapped)
    wrong_width = good.set_column(2, "amp_state", pa.array([[0.0] * 66] * 12, type=pa.list_(pa.float32(), 66)))
    with pytest.raises(ValueError, match="66 values, expected 67"):
        load_reference_motions(wrong_width)
    with pytest.raises(ValueError, match="frame spacing"):
        load_reference_motions(motions_table(clips=1, frames=12, dt=1 / 30), frame_dt=0.02)
    with pytest.raises(ValueError, match="no clip has 10 frames"):
        load_reference_motions(motions_table(clips=2, frames=9))
    renamed = good.rename_columns(["clip", "t", "s"])
    assert load_reference_motions(renamed, clip_column="clip", time_column="t", state_column="s").num_windows == 3
    with pytest.raises(FileNotFoundError, match="missing.parquet"):
        load_reference_motions(tmp_path / "missing.parquet")


# ------------------------------------------------------------------ L_pred
def test_prediction_targets_and_mask():
    # T = 4 steps, 2 envs, D = 1: next_states[t] = s_{t+1} (amp_terminal).
    next_states = torch.tensor([[[1.0], [10.0]], [[2.0], [20.0]], [[3.0], [30.0]], [[4.0], [40.0]]])
    dones = torch.tensor([[0, 0], [1, 0], [0, 0], [0, 1]])  # env 0 ends at step 1, env 1 at step 3
    targets, mask = prediction_targets(next_states, dones, horizon=2)
    assert targets.shape == (4, 2, 2, 1) and mask.shape == (4, 2, 2)
    torch.testing.assert_close(targets[:3, :, :, 0], torch.tensor(
        [[[1.0, 2.0], [10.0, 20.0]], [[2.0, 3.0], [20.0, 30.0]], [[3.0, 4.0], [30.0, 40.0]]]))
    # env 0: the terminal frame (reached by step 1) is valid; the frame after it is not.
    torch.testing.assert_close(mask[:, 0], torch.tensor([[1.0, 1.0], [1.0, 0.0], [1.0, 1.0], [1.0, 0.0]]))
    # env 1: the last step's second frame lies past the rollout.
    torch.testing.assert_close(mask[:, 1], torch.tensor([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0], [1.0, 0.0]]))
    # Inclusive variant: the terminal frame is masked too.
    _, strict = prediction_targets(next_states, dones, horizon=2, mask_terminal_frame=True)
    torch.testing.assert_close(strict[:, 0], torch.tensor([[1.0, 0.0], [0.0, 0.0], [1.0, 1.0], [1.0, 0.0]]))
    torch.testing.assert_close(strict[:, 1], torch.tensor([[1.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]]))


def test_prediction_loss_mask_and_advantage_weights():
    predicted = torch.tensor([[[1.0, 0.0], [0.0, 0.0]], [[0.0, 2.0], [3.0, 0.0]]])  # [B=2, H=2, D=2]
    targets = torch.zeros(2, 2, 2)
    mask = torch.tensor([[1.0, 0.0], [1.0, 1.0]])
    advantages = torch.tensor([[0.5], [-1.0]])
    # sample 0 (A > 0, w = 1): frame 0 -> 1; sample 1 (A < 0, w = 3): frames -> 4 + 9; |M| = 3.
    loss = prediction_loss(predicted, targets, mask, advantages, negative_weight=3.0)
    torch.testing.assert_close(loss, torch.tensor((1.0 + 3.0 * 13.0) / 3.0))
    # A masked frame's error does not count.
    predicted_bad = predicted.clone()
    predicted_bad[0, 1] = 100.0
    torch.testing.assert_close(prediction_loss(predicted_bad, targets, mask, advantages, 3.0), loss)


def test_prediction_gradients_reach_the_head_and_skip_masked_frames():
    torch.manual_seed(0)
    obs = TensorDict({"policy": torch.randn(4, 768), "depth": torch.rand(4, 1, 18, 32)}, batch_size=[4])
    actor = ParkourFormerActor(obs, {"actor": ["policy", "depth"]}, "actor", 29)
    actor(obs)
    predicted = actor.predicted_states
    predicted.retain_grad()
    mask = torch.tensor([[1.0, 1.0], [1.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    loss = prediction_loss(predicted, torch.randn(4, 2, 67), mask, torch.randn(4), 2.0)
    loss.backward()
    grad = predicted.grad
    assert bool((grad[mask == 0] == 0).all())
    assert bool((grad[mask == 1].abs().sum(-1) > 0).all())
    for name, p in actor.prediction_head.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name
    # L_pred alone never touches the action head.
    assert all(p.grad is None for p in actor.action_head.parameters())


# ------------------------------------------------------------------ discriminator
def test_style_reward_formula():
    d = torch.tensor([1.0, 0.0, -1.0, 3.0, 2.0])
    torch.testing.assert_close(style_reward(d), torch.tensor([1.0, 0.75, 0.0, 0.0, 0.75]))


def test_discriminator_separates_reference_from_shuffled_joints():
    torch.manual_seed(0)
    ref = load_reference_motions(motions_table(clips=6, frames=60, seed=1), window=10)
    mean, std = ref.frame_mean_std()
    disc = AmpDiscriminator(10, 67, (1024, 512), "relu", mean, std)
    opt = torch.optim.AdamW(disc.parameters(), lr=1e-4, weight_decay=3e-4)
    perm = torch.randperm(29)
    for _ in range(250):
        real = ref.sample(64)
        fake = shuffle_joints(ref.sample(64), perm)
        loss = disc.loss(real, fake, grad_penalty_coef=5.0)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        real, fake = ref.sample(512), shuffle_joints(ref.sample(512), perm)
        d_real, d_fake = disc(real), disc(fake)
    assert d_real.mean() > 0.5 and d_fake.mean() < -0.5
    assert (d_real > 0).float().mean() > 0.95 and (d_fake < 0).float().mean() > 0.95
    assert disc.style_reward(real).mean() > disc.style_reward(fake).mean() + 0.5


def test_generator_term_moves_predictions_not_discriminator():
    torch.manual_seed(0)
    disc = AmpDiscriminator(10, 67, (64, 32))
    history = torch.randn(5, 8, 67)
    predicted = torch.randn(5, 2, 67, requires_grad=True)
    disc.generator_loss(torch.cat([history, predicted], dim=1)).backward()
    assert predicted.grad is not None and predicted.grad.abs().sum() > 0


# ------------------------------------------------------------------ full JointPPO
NUM_ENVS, STEPS = 12, 6


def make_obs(seed: int) -> TensorDict:
    """One env step's observations in the train env contract's shapes."""
    g = torch.Generator().manual_seed(seed)
    return TensorDict(
        {
            "policy": torch.randn(NUM_ENVS, 8 * 96, generator=g),
            "depth": torch.rand(NUM_ENVS, 1, 18, 32, generator=g),
            "height_scan": torch.randn(NUM_ENVS, 33, generator=g),
            "amp": 0.3 * torch.randn(NUM_ENVS, 8 * 67, generator=g),
            "critic": torch.randn(NUM_ENVS, 99, generator=g),
        },
        batch_size=[NUM_ENVS],
    )


def runner_cfg(actor_class: str, motion_file: str, actor_kwargs: dict | None = None, **alg) -> dict:
    """The train_cfg dict rsl-rl's OnPolicyRunner hands to construct_algorithm."""
    return {
        "num_steps_per_env": STEPS,
        "obs_groups": {"actor": ["policy", "depth"], "critic": ["critic", "height_scan"], "amp": ["amp"]},
        "algorithm": {
            "class_name": "stages.train.algorithms.joint_ppo:JointPPO",
            "num_learning_epochs": 2,
            "num_mini_batches": 2,
            "learning_rate": 1e-3,
            "amp_cfg": {"motion_file": motion_file, "hidden_dims": [128, 64], **alg.pop("amp_cfg", {})},
            "prediction_cfg": alg.pop("prediction_cfg", {}),
            **alg,
        },
        "actor": {"class_name": actor_class, **(actor_kwargs or {})},
        "critic": {"class_name": "rsl_rl.models:MLPModel", "hidden_dims": [64, 64], "obs_normalization": True},
        "multi_gpu": None,
    }


ENV = types.SimpleNamespace(num_envs=NUM_ENVS, num_actions=29)
"""What construct_algorithm reads from a VecEnv."""


@pytest.fixture(scope="module")
def motion_file(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("motions") / "motions.parquet"
    pq.write_table(motions_table(), path)
    return str(path)


def rollout(alg: JointPPO, seed: int = 0) -> None:
    """Fill the storage from random env outputs of the right shapes, then compute returns."""
    g = torch.Generator().manual_seed(seed)
    obs = make_obs(seed)
    with torch.inference_mode():
        for step in range(STEPS):
            alg.act(obs)
            next_obs = make_obs(seed * 100 + step + 1)
            dones = torch.rand(NUM_ENVS, generator=g) < 0.2
            extras = {"time_outs": torch.zeros(NUM_ENVS, dtype=torch.bool),
                      "amp_terminal": 0.3 * torch.randn(NUM_ENVS, 67, generator=g)}
            alg.process_env_step(next_obs, torch.randn(NUM_ENVS, generator=g), dones, extras)
            obs = next_obs
        alg.compute_returns(obs)


@pytest.mark.parametrize("class_name", [
    "shared.models.parkourformer:ParkourFormerActor",
    "shared.models.baselines:MLPActor",
    "shared.models.baselines:MoEActor",
    "shared.models.baselines:TransformerActor",
])
def test_model_swap_by_config(class_name, motion_file):
    torch.manual_seed(0)
    alg = JointPPO.construct_algorithm(make_obs(0), ENV, runner_cfg(class_name, motion_file), "cpu")
    assert type(alg.actor).__name__ == class_name.rsplit(":", 1)[1]
    assert isinstance(alg.critic, MLPModel) and isinstance(alg.storage, AmpRolloutStorage)
    assert alg.predicts == (class_name.endswith("ParkourFormerActor"))
    actions = alg.act(make_obs(1))
    assert actions.shape == (NUM_ENVS, 29)


@pytest.mark.parametrize("class_name", [
    "shared.models.parkourformer:ParkourFormerActor",
    "shared.models.baselines:MLPActor",
])
def test_full_update_on_synthetic_rollout(class_name, motion_file):
    torch.manual_seed(0)
    alg = JointPPO.construct_algorithm(make_obs(0), ENV, runner_cfg(class_name, motion_file), "cpu")
    groups = {"actor": alg.actor, "critic": alg.critic, "discriminator": alg.discriminator}
    if alg.predicts:
        groups["prediction_head"] = alg.actor.prediction_head
    before = {name: [p.detach().clone() for p in m.parameters()] for name, m in groups.items()}

    rollout(alg)
    task_rewards = alg.storage.rewards.clone()
    assert 0.0 <= alg.style_reward_mean <= 1.0
    losses = alg.update()

    expected = {"surrogate", "value", "entropy", "amp", "amp_grad_penalty", "disc_reference", "disc_policy",
                "disc_accuracy", "style_reward", "prediction_valid_fraction"}
    if alg.predicts:
        expected |= {"prediction", "prediction_generator", "grad_norm_surrogate", "grad_norm_prediction"}
    assert expected <= set(losses)
    assert all(np.isfinite(v) for v in losses.values()), losses
    assert 0.0 < losses["prediction_valid_fraction"] <= 1.0
    assert 0.0 <= losses["disc_accuracy"] <= 1.0
    if alg.predicts:
        assert losses["grad_norm_surrogate"] > 0 and losses["grad_norm_prediction"] > 0
    assert alg.last_losses == losses
    for name, module in groups.items():
        moved = [not torch.equal(a, b) for a, b in zip(before[name], module.parameters(), strict=True)]
        assert all(moved), f"{name}: {moved.count(False)} of {len(moved)} parameter tensors did not change"
    assert torch.isfinite(task_rewards).all()
    assert alg.storage.step == 0  # cleared for the next rollout


@pytest.mark.parametrize("accuracy, steps", [(0.9, False), (0.7, True)])
def test_discriminator_steps_only_while_its_accuracy_is_at_most_max_accuracy(accuracy, steps, motion_file):
    """amp.max_accuracy 0.8: a mini-batch on which D scores 0.9 leaves D as it was; at 0.7 D learns."""
    torch.manual_seed(0)
    cfg = runner_cfg("shared.models.baselines:MLPActor", motion_file, amp_cfg={"max_accuracy": 0.8})
    alg = JointPPO.construct_algorithm(make_obs(0), ENV, cfg, "cpu")
    loss = alg.discriminator.loss
    alg.discriminator.loss = lambda *a, **k: loss(*a, **k) | {"accuracy": torch.tensor(accuracy)}
    before = [p.detach().clone() for p in alg.discriminator.parameters()]
    rollout(alg)
    losses = alg.update()
    moved = [not torch.equal(a, b) for a, b in zip(before, alg.discriminator.parameters(), strict=True)]
    assert all(moved) if steps else not any(moved)
    assert losses["disc_step_fraction"] == float(steps)
    with pytest.raises(ConfigError, match="max_accuracy"):
        build(AmpConfig, {"max_accuracy": 0.5})


def test_amp_disabled_leaves_rewards_and_discriminator_alone(motion_file):
    """amp.enabled false (a teacher): the task reward reaches GAE unchanged, D never steps or is scored,
    and the actor and prediction head still learn."""
    torch.manual_seed(0)
    cfg = runner_cfg("shared.models.parkourformer:ParkourFormerActor", motion_file,
                     amp_cfg={"enabled": False, "style_reward_weight": 0.5, "loss_coef": 0.1})
    alg = JointPPO.construct_algorithm(make_obs(0), ENV, cfg, "cpu")
    calls = []
    for name in ("loss", "generator_loss", "style_reward"):
        fn = getattr(alg.discriminator, name)
        setattr(alg.discriminator, name, lambda *a, _fn=fn, _n=name, **k: calls.append(_n) or _fn(*a, **k))
    d_before = [p.detach().clone() for p in alg.discriminator.parameters()]
    actor_before = [p.detach().clone() for p in alg.actor.parameters()]
    g = torch.Generator().manual_seed(3)
    obs, task = make_obs(0), []
    with torch.inference_mode():
        for step in range(STEPS):
            alg.act(obs)
            obs = make_obs(step + 1)
            task.append(torch.randn(NUM_ENVS, generator=g))
            alg.process_env_step(obs, task[-1], torch.zeros(NUM_ENVS, dtype=torch.bool),
                                 {"amp_terminal": torch.randn(NUM_ENVS, 67, generator=g)})
        alg.compute_returns(obs)
    torch.testing.assert_close(alg.storage.rewards.squeeze(-1), torch.stack(task))
    losses = alg.update()
    assert calls == []
    assert all(torch.equal(a, b) for a, b in zip(d_before, alg.discriminator.parameters(), strict=True))
    assert any(not torch.equal(a, b) for a, b in zip(actor_before, alg.actor.parameters(), strict=True))
    assert losses["disc_step_fraction"] == 0.0 and "disc_accuracy" not in losses and "amp" not in losses
    assert losses["prediction"] > 0 and "prediction_generator" not in losses
    assert all(np.isfinite(v) for v in losses.values()), losses


def test_style_reward_is_added_before_returns(motion_file):
    torch.manual_seed(0)
    cfg = runner_cfg("shared.models.parkourformer:ParkourFormerActor", motion_file,
                     amp_cfg={"style_reward_weight": 0.5, "step_dt": 0.1})
    alg = JointPPO.construct_algorithm(make_obs(0), ENV, cfg, "cpu")
    g = torch.Generator().manual_seed(3)
    obs = make_obs(0)
    task = []
    with torch.inference_mode():
        for step in range(STEPS):
            alg.act(obs)
            obs = make_obs(step + 1)
            rewards = torch.randn(NUM_ENVS, generator=g)
            task.append(rewards)
            alg.process_env_step(obs, rewards, torch.zeros(NUM_ENVS, dtype=torch.bool),
                                 {"amp_terminal": torch.randn(NUM_ENVS, 67, generator=g)})
        style = alg.rollout_style_reward()
        alg.compute_returns(obs)
    torch.testing.assert_close(alg.storage.rewards.squeeze(-1), torch.stack(task) + 0.05 * style)
    # The style reward scores [s_{t-7..t}; ŝ] with the ŝ of the rollout forward pass.
    window = torch.cat([alg.storage.amp_history()[2, 3], alg.storage.predicted_states[2, 3]], dim=0)
    torch.testing.assert_close(style[2, 3], alg.discriminator.style_reward(window.unsqueeze(0))[0])


@pytest.mark.parametrize("grad_to_prediction", [True, False])
def test_discriminator_gradient_to_prediction_head_is_a_switch(grad_to_prediction, motion_file):
    # With no L_pred and an action head blind to ŝ, only the generator term can move the prediction head.
    torch.manual_seed(0)
    cfg = runner_cfg("shared.models.parkourformer:ParkourFormerActor", motion_file,
                     actor_kwargs={"future_to_action": False},
                     amp_cfg={"grad_to_prediction": grad_to_prediction, "loss_coef": 1.0},
                     prediction_cfg={"loss_coef": 0.0})
    alg = JointPPO.construct_algorithm(make_obs(0), ENV, cfg, "cpu")
    head_before = [p.detach().clone() for p in alg.actor.prediction_head.parameters()]
    rollout(alg)
    losses = alg.update()
    moved = any(not torch.equal(a, b) for a, b in zip(head_before, alg.actor.prediction_head.parameters(),
                                                       strict=True))
    assert moved == grad_to_prediction
    assert ("prediction_generator" in losses) == grad_to_prediction
    assert np.isfinite(losses["prediction"])  # still logged with c2 = 0


def test_checkpoint_roundtrip_with_weights_only(motion_file, tmp_path):
    torch.manual_seed(0)
    cfg = runner_cfg("shared.models.parkourformer:ParkourFormerActor", motion_file)
    alg = JointPPO.construct_algorithm(make_obs(0), ENV, cfg, "cpu")
    rollout(alg)
    alg.update()
    path = tmp_path / "model.pt"
    torch.save({**alg.save(), "iter": 1, "infos": None}, path)
    loaded = torch.load(path, weights_only=True)

    torch.manual_seed(1)
    fresh = JointPPO.construct_algorithm(make_obs(0), ENV, runner_cfg(
        "shared.models.parkourformer:ParkourFormerActor", motion_file), "cpu")
    assert fresh.load(loaded, None, strict=True)
    for a, b in ((alg.actor, fresh.actor), (alg.critic, fresh.critic), (alg.discriminator, fresh.discriminator)):
        for (name, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
            assert torch.equal(x, y), name
    assert fresh.disc_optimizer.state_dict()["state"].keys() == alg.disc_optimizer.state_dict()["state"].keys()
    # Resume: the next update runs from the loaded state.
    rollout(fresh, seed=5)
    assert all(np.isfinite(v) for v in fresh.update().values())


def test_env_contract_errors(motion_file):
    alg = JointPPO.construct_algorithm(make_obs(0), ENV, runner_cfg(
        "shared.models.baselines:MLPActor", motion_file), "cpu")
    obs = make_obs(1)
    with torch.inference_mode():
        alg.act(obs)
        with pytest.raises(KeyError, match="amp_terminal"):
            alg.process_env_step(obs, torch.zeros(NUM_ENVS), torch.zeros(NUM_ENVS), {})
        with pytest.raises(ValueError, match=r"amp_terminal.*\(12, 66\)"):
            alg.process_env_step(obs, torch.zeros(NUM_ENVS), torch.zeros(NUM_ENVS),
                                 {"amp_terminal": torch.zeros(NUM_ENVS, 66)})
    with pytest.raises(Exception, match="algorithm.amp_cfg.grad_penalty_coef"):
        JointPPO.construct_algorithm(make_obs(0), ENV, runner_cfg(
            "shared.models.baselines:MLPActor", motion_file, amp_cfg={"grad_penalty_coef": -1.0}), "cpu")


# ------------------------------------------------------------------ multi-GPU reduction (gloo on CPU)
def _reduce_worker(rank: int, world: int, port: int, motion_file: str, queue) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    torch.set_num_threads(1)
    torch.distributed.init_process_group("gloo", rank=rank, world_size=world)
    try:
        torch.manual_seed(0)  # identical weights on both ranks
        obs = make_obs(0)
        groups = {"actor": ["policy", "depth"], "critic": ["critic"]}
        actor = ParkourFormerActor(obs, groups, "actor", 29, num_layers=1, token_dim=32, ffn_hidden_dim=32,
                                   context_dim=8, prediction_hidden_dims=(32,), action_hidden_dims=(32,))
        critic = MLPModel(obs, groups, "critic", 1, hidden_dims=[16])
        storage = AmpRolloutStorage(NUM_ENVS, STEPS, obs, [29], "amp")
        alg = JointPPO(actor, critic, storage, amp_cfg={"motion_file": motion_file, "hidden_dims": [16]},
                       multi_gpu_cfg={"global_rank": rank, "local_rank": rank, "world_size": world})
        for p in alg.actor.parameters():
            p.grad = torch.full_like(p, float(rank + 1))
        for p in chain_params(alg.critic, alg.discriminator):
            p.grad = torch.full_like(p, 10.0 * (rank + 1))
        alg.reduce_parameters()
        head = torch.cat([p.grad.flatten() for p in alg.actor.prediction_head.parameters()])
        disc = torch.cat([p.grad.flatten() for p in alg.discriminator.parameters()])
        queue.put((rank, head.min().item(), head.max().item(), disc.min().item(), disc.max().item()))
    finally:
        torch.distributed.destroy_process_group()


def chain_params(*modules):
    for m in modules:
        yield from m.parameters()


def test_multi_gpu_reduction_covers_prediction_head_and_discriminator(motion_file):
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    port = 29500 + os.getpid() % 1000
    procs = [ctx.Process(target=_reduce_worker, args=(r, 2, port, motion_file, queue)) for r in range(2)]
    for p in procs:
        p.start()
    results = sorted(queue.get(timeout=120) for _ in procs)
    for p in procs:
        p.join(timeout=60)
        assert p.exitcode == 0
    for _, head_min, head_max, disc_min, disc_max in results:
        assert head_min == head_max == pytest.approx(1.5)  # mean of 1 and 2
        assert disc_min == disc_max == pytest.approx(15.0)  # mean of 10 and 20


def test_windows_crossing_a_reset_are_found_and_ignored():
    from stages.train.algorithms.joint_ppo import crosses_reset

    g = torch.Generator().manual_seed(0)
    real = torch.randn(5, 8, 67, generator=g)
    filled = real.clone()
    filled[:, :6] = filled[:, :1]  # two steps after a reset: six copies of the first frame
    assert not crosses_reset(real).any() and crosses_reset(filled).all()
    fresh = real[:, :1].expand(5, 8, 67)  # the reset step itself
    assert crosses_reset(fresh).all()
    # D's policy loss ignores weighted-out windows: the same loss with or without them
    d = AmpDiscriminator(10, 67, (32,))
    ref = torch.randn(6, 10, 67, generator=g)
    pol = torch.cat([torch.randn(4, 10, 67, generator=g), torch.cat([fresh[:4], real[:4, :2]], 1)])
    w = (~crosses_reset(pol[:, :8])).float()
    assert w.tolist() == [1.0] * 4 + [0.0] * 4
    full = d.loss(ref, pol, 0.0, w)["policy_loss"]
    assert torch.allclose(full, d.loss(ref, pol[:4], 0.0)["policy_loss"])


def test_discriminator_joint_set_and_accuracy():
    from shared import amp_state
    from shared.g1 import JOINT_NAMES
    from stages.train.algorithms.joint_ppo import amp_features

    keep = amp_features((r"(left|right)_wrist_yaw_joint",))
    assert int((~keep).sum()) == 4
    j = JOINT_NAMES.index("left_wrist_yaw_joint")
    assert not keep[amp_state.SLICES["joint_pos"].start + j] and not keep[amp_state.SLICES["joint_vel"].start + j]
    d = AmpDiscriminator(10, 67, (32,), features=keep)
    assert d.mlp[0].in_features == 10 * 63
    g = torch.Generator().manual_seed(1)
    w = torch.randn(3, 10, 67, generator=g)
    moved = w.clone()
    moved[..., amp_state.SLICES["joint_pos"].start + j] += 5.0  # D cannot see the excluded joint
    assert torch.allclose(d(w), d(moved))
    ref, pol = torch.randn(8, 10, 67, generator=g), torch.randn(8, 10, 67, generator=g)
    out = d.loss(ref, pol, 0.0)
    d_ref, d_pol = d(ref), d(pol)
    hand = 0.5 * ((d_ref > 0).float().mean() + (d_pol < 0).float().mean())
    assert torch.isclose(out["accuracy"], hand)
    with pytest.raises(ConfigError, match="exclude_joints"):
        build(AmpConfig, {"exclude_joints": ["left_tail_joint"]})


def test_prediction_loss_in_reference_std_units():
    g = torch.Generator().manual_seed(2)
    pred, tgt = torch.randn(4, 2, 67, generator=g), torch.randn(4, 2, 67, generator=g)
    mask, adv = torch.ones(4, 2), torch.ones(4)
    raw = prediction_loss(pred, tgt, mask, adv, 2.0)
    scale = torch.full((67,), 0.5)
    assert torch.isclose(prediction_loss(pred, tgt, mask, adv, 2.0, scale), raw / 0.25)
    # a feature with a small reference spread weighs as much as a wide one
    only = torch.zeros(67)
    only[0] = 1.0
    s = torch.ones(67)
    s[0] = 0.1
    assert torch.isclose(prediction_loss(only.expand(1, 2, 67), torch.zeros(1, 2, 67), torch.ones(1, 2),
                                         torch.ones(1), 1.0, s), torch.tensor(100.0))  # (1 / 0.1)^2 per frame


def test_without_future_prediction_d_sees_the_real_states_only(motion_file):
    # No head: no L_pred, D's input is the 8 real states (8 x features), the reference windows 8 frames.
    torch.manual_seed(0)
    cfg = runner_cfg("shared.models.parkourformer:ParkourFormerActor", motion_file,
                     actor_kwargs={"prediction_head": False}, amp_cfg={"window_future": False})
    alg = JointPPO.construct_algorithm(make_obs(0), ENV, cfg, "cpu")
    full = JointPPO.construct_algorithm(make_obs(0), ENV, runner_cfg(
        "shared.models.parkourformer:ParkourFormerActor", motion_file), "cpu")
    assert not alg.predicts and alg.discriminator.window == 8 and alg.reference.window == 8
    features = int(alg.discriminator.features.sum())
    assert alg.discriminator.mlp[0].in_features == 8 * features
    assert full.discriminator.mlp[0].in_features == 10 * features
    rollout(alg)
    style = alg.rollout_style_reward()
    window = alg.storage.amp_history()[2, 3]
    torch.testing.assert_close(style[2, 3], alg.discriminator.style_reward(window.unsqueeze(0))[0])
    losses = alg.update()
    assert "prediction" not in losses and "prediction_generator" not in losses
    assert all(np.isfinite(v) for v in losses.values()), losses


# ------------------------------------------------------------------ left-right symmetry (stages/train/symmetry.py)
SYM_ENV = types.SimpleNamespace(num_envs=NUM_ENVS, num_actions=29, driven_ids=None, cfg=types.SimpleNamespace(
    gait=types.SimpleNamespace(clock=False),
    observations=types.SimpleNamespace(height_scan=types.SimpleNamespace(grid_shape=(3, 11)))))
"""A VecEnv as the mirror function reads it: no gait clock, a 3 x 11 height-scan grid (make_obs)."""


def symmetry_cfg(augmentation: bool, mirror_coef: float) -> dict:
    return {"use_data_augmentation": augmentation, "use_mirror_loss": mirror_coef > 0,
            "mirror_loss_coeff": mirror_coef, "data_augmentation_func": "stages.train.symmetry:augment"}


@pytest.mark.parametrize("class_name", [
    "shared.models.parkourformer:ParkourFormerActor",
    "shared.models.baselines:MLPActor",
])
def test_symmetry_augmentation_update(class_name, motion_file):
    """Mirrored samples join the PPO loss (the normalisers see 2x the rollout); L_pred and D keep working."""
    torch.manual_seed(0)
    alg = JointPPO.construct_algorithm(make_obs(0), SYM_ENV, runner_cfg(
        class_name, motion_file, symmetry_cfg=symmetry_cfg(True, 0.5)), "cpu")
    assert alg.symmetry is not None and alg.symmetry.env is SYM_ENV
    rollout(alg)
    losses = alg.update()
    assert all(np.isfinite(v) for v in losses.values()), losses
    assert losses["symmetry"] > 0 and ("prediction" in losses) == alg.predicts
    assert int(alg.critic.obs_normalizer.count) == 2 * STEPS * NUM_ENVS


def test_logged_mirror_loss_runs_once_per_update_without_a_graph(motion_file):
    """Augmentation without the mirror loss: |pi(M o) - M pi(o)|^2 is measured on the first mini-batch
    only, under no_grad (rsl-rl's compute_loss would run a [2B] actor pass with autograd every mini-batch)."""
    torch.manual_seed(0)
    alg = JointPPO.construct_algorithm(make_obs(0), SYM_ENV, runner_cfg(
        "shared.models.baselines:MLPActor", motion_file, symmetry_cfg=symmetry_cfg(True, 0.0)), "cpu")
    seen = []
    compute = alg.symmetry.compute_loss
    alg.symmetry.compute_loss = lambda *a, **k: seen.append(torch.is_grad_enabled()) or compute(*a, **k)
    rollout(alg)
    losses = alg.update()
    assert seen == [False]
    assert losses["symmetry"] > 0


def test_mirror_loss_makes_the_actor_equivariant(motion_file):
    """With the mirror loss alone, |pi(M o) - M pi(o)|^2 falls over updates; logged but inert at weight 0."""
    def symmetry_losses(coef: float) -> list[float]:
        torch.manual_seed(0)
        alg = JointPPO.construct_algorithm(make_obs(0), SYM_ENV, runner_cfg(
            "shared.models.baselines:MLPActor", motion_file, symmetry_cfg=symmetry_cfg(False, coef)), "cpu")
        out = []
        for k in range(6):
            rollout(alg, seed=k)
            out.append(alg.update()["symmetry"])
        assert int(alg.critic.obs_normalizer.count) == 6 * STEPS * NUM_ENVS  # no augmentation: the rollout only
        return out

    trained, logged = symmetry_losses(20.0), symmetry_losses(0.0)
    assert trained[-1] < 0.5 * trained[0], trained
    assert trained[-1] < 0.5 * logged[-1], (trained, logged)


def test_the_mirror_joins_the_update_at_its_start_iteration_and_a_resume_keeps_the_count(motion_file):
    """symmetry.start_iteration 2: updates 0-1 are plain PPO (the normaliser sees the rollout once, no
    symmetry loss), from update 2 on the mirrored samples join; a runner resuming at iteration 3 sets the count."""
    from stages.train.runner import TrainRunner

    torch.manual_seed(0)
    alg = JointPPO.construct_algorithm(make_obs(0), SYM_ENV, runner_cfg(
        "shared.models.baselines:MLPActor", motion_file,
        symmetry_cfg=symmetry_cfg(True, 0.0) | {"start_iteration": 2}), "cpu")
    assert alg.symmetry_start == 2 and "start_iteration" not in vars(alg.symmetry)
    counts, logged = [], []
    for k in range(3):
        rollout(alg, seed=k)
        logged.append("symmetry" in alg.update())
        counts.append(int(alg.critic.obs_normalizer.count))
    per = STEPS * NUM_ENVS
    assert counts == [per, 2 * per, 4 * per] and logged == [False, False, True]

    runner = types.SimpleNamespace(alg=types.SimpleNamespace(load=lambda *a: True, num_updates=0),
                                   current_learning_iteration=0, device="cpu")
    with unittest.mock.patch("stages.train.runner.load_checkpoint", return_value={"iter": 2}):
        TrainRunner.load(runner, "model_2.pt")
    assert runner.current_learning_iteration == 3 and runner.alg.num_updates == 3


def test_symmetry_is_off_by_default_and_in_the_train_config():
    from stages.train.config import TrainConfig

    assert TrainConfig().rsl_rl_cfg("m.parquet", "cpu")["algorithm"]["symmetry_cfg"] is None
    cfg = build(TrainConfig, {"symmetry": {"augmentation": True}}, "train")
    sym = cfg.rsl_rl_cfg("m.parquet", "cpu")["algorithm"]["symmetry_cfg"]
    assert sym == symmetry_cfg(True, 0.0) | {"start_iteration": 0}
    with pytest.raises(ConfigError, match="start_iteration: 50 is set, but neither augmentation"):
        build(TrainConfig, {"symmetry": {"start_iteration": 50}}, "train")
    with pytest.raises(ConfigError, match="start_iteration: must be >= 0"):
        build(TrainConfig, {"symmetry": {"augmentation": True, "start_iteration": -1}}, "train")
    with pytest.raises(ConfigError, match="mirror_loss_coef"):
        build(TrainConfig, {"symmetry": {"mirror_loss_coef": -1.0}}, "train")


def test_update_calls_the_iteration_hook_with_the_iteration_of_the_next_rollout(motion_file):
    torch.manual_seed(0)
    alg = JointPPO.construct_algorithm(make_obs(0), ENV, runner_cfg("shared.models.baselines:MLPActor", motion_file),
                                       "cpu")
    seen: list[int] = []
    alg.iteration_hooks.append(seen.append)
    alg.num_updates = 7  # as a resume at iteration 7 sets it
    for _ in range(2):
        rollout(alg)
        alg.update()
    assert seen == [8, 9]


def test_noise_cap_projects_a_bounded_std_and_sets_a_scheduled_one(motion_file):
    from stages.train.config import TrainConfig
    from stages.train.noise_cap import NoiseCap

    torch.manual_seed(0)
    cfg = runner_cfg("shared.models.baselines:MLPActor", motion_file)
    cfg["actor"]["distribution_cfg"] = {"class_name": "GaussianDistribution", "init_std": 0.5, "std_type": "scalar",
                                        "std_range": (1e-6, 0.5)}
    alg = JointPPO.construct_algorithm(make_obs(0), ENV, cfg, "cpu")
    dist = alg.actor.distribution
    # rsl-rl's clamp alone: a std parameter above the bound gets no gradient, so it can never come down
    with torch.no_grad():
        dist.std_param.fill_(0.52)
    alg.actor(make_obs(1), stochastic_output=True)
    dist.std_param.grad = None
    alg.actor.get_output_log_prob(torch.zeros(NUM_ENVS, 29)).sum().backward()
    assert float(dist.std_param.grad.abs().max()) == 0.0

    bounded = NoiseCap(dist, 0.5, None)
    bounded(7)  # as the stage calls it before the first rollout of a resume at 7
    assert torch.all(dist.std_param == 0.5) and dist.std_range == [1e-6, 0.5]
    alg.actor(make_obs(1), stochastic_output=True)
    dist.std_param.grad = None
    alg.actor.get_output_log_prob(torch.zeros(NUM_ENVS, 29)).sum().backward()
    assert float(dist.std_param.grad.abs().min()) > 0.0  # learnable again at the bound
    dist.std_param.grad = None
    with torch.no_grad():
        dist.std_param[0] = 0.1  # below the bound: kept
    bounded(8)
    assert float(dist.std_param.detach()[0]) == pytest.approx(0.1)

    cap = NoiseCap(dist, 0.5, ((8, 0.5), (10, 0.3)))
    assert [cap.bound(i) for i in (0, 8, 9, 10, 50)] == pytest.approx([0.5, 0.5, 0.4, 0.3, 0.3])
    assert NoiseCap(dist, 0.35, ((8, 0.5), (10, 0.3))).bound(8) == pytest.approx(0.35)
    alg.iteration_hooks.append(cap)
    alg.num_updates = 7
    cap(7)
    for it in (8, 9, 10):
        rollout(alg, seed=it)
        alg.update()  # a scheduled std is set, not learned: every joint's std is the schedule's after the update
        assert alg.num_updates == it
        assert dist.std_range == pytest.approx([cap.bound(it)] * 2)
        assert torch.allclose(dist.std_param.detach(), torch.full((29,), cap.bound(it)))
        alg.actor(make_obs(it), stochastic_output=True)
        assert torch.allclose(alg.actor.output_std, torch.full((NUM_ENVS, 29), cap.bound(it)))

    with pytest.raises(ValueError, match="neither max_std nor a schedule"):
        NoiseCap(dist, None, None)
    with pytest.raises(ConfigError, match="noise_std_schedule: iterations must be >= 0 and non-decreasing"):
        build(TrainConfig, {"model": {"noise_std_schedule": [[500, 0.5], [400, 0.3]]}}, "train")
    with pytest.raises(ConfigError, match="noise_std_schedule: every std must be > 0"):
        build(TrainConfig, {"model": {"noise_std_schedule": [[500, 0.5], [900, 0.0]]}}, "train")
    with pytest.raises(ConfigError, match=r"noise_std_schedule: expected tuple\[tuple\[int, float\]"):
        build(TrainConfig, {"model": {"noise_std_schedule": [[500, 0.5, 1.0]]}}, "train")
    with pytest.raises(ConfigError, match="noise_std_schedule: expected at least one"):
        build(TrainConfig, {"model": {"noise_std_schedule": []}}, "train")
    assert build(TrainConfig, {"model": {"noise_std_schedule": [[400, 0.5], [900, 0.25]]}},
                 "train").model.noise_std_schedule == ((400, 0.5), (900, 0.25))
