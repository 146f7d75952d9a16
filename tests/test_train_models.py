"""ParkourFormer actor, the Table 1 baselines and their ONNX export (shared/models)."""

from __future__ import annotations

import json

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch
from rsl_rl.utils import resolve_class
from tensordict import TensorDict

from shared.config import ConfigError
from shared.models import MLPActor, MoEActor, ParkourFormerActor, TransformerActor, export_onnx
from shared.models.attention import ConditionalSwiGLU

torch.set_num_threads(1)

N = 6
GROUPS = {"actor": ["policy", "depth"], "critic": ["critic"]}
ACTORS = [ParkourFormerActor, MLPActor, MoEActor, TransformerActor]


def make_obs(n: int = N, seed: int = 0) -> TensorDict:
    """Observations in the train env contract's shapes."""
    g = torch.Generator().manual_seed(seed)
    return TensorDict(
        {
            "policy": torch.randn(n, 8 * 96, generator=g),
            "depth": torch.rand(n, 1, 18, 32, generator=g),
            "critic": torch.randn(n, 99, generator=g),
            "amp": torch.randn(n, 8 * 67, generator=g),
        },
        batch_size=[n],
    )


@pytest.mark.parametrize("cls", ACTORS, ids=lambda c: c.__name__)
def test_actor_shapes(cls):
    torch.manual_seed(0)
    obs = make_obs()
    model = cls(obs, GROUPS, "actor", 29)
    actions = model(obs, stochastic_output=True)
    assert actions.shape == (N, 29)
    assert model.get_output_log_prob(actions).shape == (N,)
    assert model.output_entropy.shape == (N,)
    assert model.output_std.shape[-1] == 29
    assert model.output_mean.shape == (N, 29)
    mean, std = model.output_distribution_params
    assert model.get_kl_divergence((mean, std), (mean + 0.1, std)).shape == (N,)
    deterministic = model(obs)
    assert torch.allclose(deterministic, model.output_mean)
    if cls is ParkourFormerActor:
        assert model.predicts_future and model.predicted_states.shape == (N, 2, 67)
    else:
        assert not model.predicts_future and model.predicted_states is None
    assert model.get_hidden_state() is None and model.is_recurrent is False


def test_parkourformer_ablation_shapes_and_inputs():
    torch.manual_seed(0)
    obs = make_obs()
    # w/o RGB-D query: depth still conditions the FFN through c_t.
    no_query = ParkourFormerActor(obs, GROUPS, "actor", 29, rgbd_query=False)
    assert no_query.fusion.in_features == 128
    # w/o future prediction: the action head sees Q^L (2 x 128) only.
    no_future = ParkourFormerActor(obs, GROUPS, "actor", 29, future_to_action=False)
    assert no_future.action_head[0].in_features == 256
    full = ParkourFormerActor(obs, GROUPS, "actor", 29)
    assert full.action_head[0].in_features == 256 + 2 * 67
    for model in (no_query, no_future):
        assert model(obs).shape == (N, 29) and model.predicted_states.shape == (N, 2, 67)

    # Without future prediction, the prediction head cannot move the action.
    with torch.no_grad():
        before = no_future(obs).clone()
        for p in no_future.prediction_head.parameters():
            p.add_(1.0)
        assert torch.equal(no_future(obs), before)
        # With it, it does.
        before = full(obs).clone()
        for p in full.prediction_head.parameters():
            p.add_(1.0)
        assert not torch.allclose(full(obs), before)

    # Depth reaches the action in the full model; a depth-free variant needs no depth group.
    other_depth = obs.clone()
    other_depth["depth"] = torch.rand(N, 1, 18, 32)
    with torch.no_grad():
        assert not torch.allclose(full(obs), full(other_depth))
    blind = ParkourFormerActor(obs, {"actor": ["policy"]}, "actor", 29, rgbd_query=False, conditional_ffn=False)
    assert blind.depth_encoder is None and blind(obs).shape == (N, 29)


def test_conditional_ffn_equals_formula():
    # FFN(x, c) = W5(SiLU(W3 x + C1 c) ⊙ (W4 x + C2 c)) with hand-set weights.
    ffn = ConditionalSwiGLU(dim=2, hidden_dim=3, context_dim=2)
    w3 = np.array([[1.0, -0.5], [0.2, 0.3], [-1.0, 2.0]])
    w4 = np.array([[0.5, 0.5], [-0.3, 1.0], [2.0, 0.0]])
    w5 = np.array([[1.0, 0.0, -1.0], [0.5, 2.0, 0.25]])
    c1 = np.array([[0.1, 0.0], [0.0, -0.2], [0.3, 0.3]])
    c2 = np.array([[1.0, -1.0], [0.5, 0.0], [0.0, 0.2]])
    with torch.no_grad():
        for layer, w in ((ffn.w3, w3), (ffn.w4, w4), (ffn.w5, w5), (ffn.c1, c1), (ffn.c2, c2)):
            layer.weight.copy_(torch.tensor(w, dtype=torch.float32))
    x = np.array([[[0.3, -1.2], [2.0, 0.5]]])  # [B=1, L=2, D=2]
    c = np.array([[0.7, -0.4]])  # [B=1, Dc=2]

    def silu(v):
        return v / (1.0 + np.exp(-v))

    expected = np.stack([w5 @ (silu(w3 @ xi + c1 @ c[0]) * (w4 @ xi + c2 @ c[0])) for xi in x[0]])[None]
    got = ffn(torch.tensor(x, dtype=torch.float32), torch.tensor(c, dtype=torch.float32)).detach().numpy()
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)
    # The context really modulates: another c, another output.
    other = ffn(torch.tensor(x, dtype=torch.float32), torch.zeros(1, 2)).detach().numpy()
    assert not np.allclose(other, got)


def test_moe_gate_is_a_distribution():
    torch.manual_seed(0)
    obs = make_obs()
    model = MoEActor(obs, GROUPS, "actor", 29)
    weights = model.expert_weights(*model.split_obs(obs))
    assert weights.shape == (N, 4) and bool((weights > 0).all())
    torch.testing.assert_close(weights.sum(-1), torch.ones(N))
    assert len(model.experts) == 4
    # The output is the gate-weighted sum of the expert outputs.
    history, depth = model.split_obs(obs)
    latent = model._latent(history, depth)
    mixed = sum(weights[:, e : e + 1] * model.experts[e](latent) for e in range(4))
    torch.testing.assert_close(model(obs), mixed)


def test_bad_observation_groups_name_the_group():
    obs = make_obs()
    obs["policy"] = torch.randn(N, 700)
    with pytest.raises(ValueError, match="'policy'.*768"):
        ParkourFormerActor(obs, GROUPS, "actor", 29)
    with pytest.raises(ValueError, match="depth group"):
        MLPActor(make_obs(), {"actor": ["policy"]}, "actor", 29)
    with pytest.raises(ValueError, match="'nope' not in"):
        MLPActor(make_obs(), {"actor": ["policy", "nope"]}, "actor", 29)


def test_history_normalization_is_per_frame():
    torch.manual_seed(0)
    obs = make_obs(64)
    obs["policy"] = obs["policy"] * 3.0 + 5.0
    model = TransformerActor(obs, GROUPS, "actor", 29)
    model.train()
    model.update_normalization(obs)
    frames = obs["policy"].reshape(-1, 96)
    torch.testing.assert_close(model.obs_normalizer.mean, frames.mean(0), rtol=1e-4, atol=1e-4)
    assert model.obs_normalizer.count.item() == 64 * 8


@pytest.mark.parametrize("class_name", [
    "shared.models.parkourformer:ParkourFormerActor",
    "shared.models.baselines:MLPActor",
    "shared.models.baselines:MoEActor",
    "shared.models.baselines:TransformerActor",
])
def test_model_resolves_from_config_string(class_name):
    # The exact call rsl-rl's construct_algorithm makes: resolve_class(cfg) then Class(obs, groups, set, dim, **cfg).
    cls, kwargs = resolve_class({"class_name": class_name, "distribution_cfg": {"class_name": "GaussianDistribution",
                                                                                  "init_std": 0.5}})
    model = cls(make_obs(), GROUPS, "actor", 29, **kwargs)
    assert type(model).__name__ == class_name.rsplit(":", 1)[1]
    model(make_obs(), stochastic_output=True)
    torch.testing.assert_close(model.output_std, torch.full((N, 29), 0.5))


@pytest.mark.parametrize("cls", ACTORS, ids=lambda c: c.__name__)
def test_onnx_export_matches_torch(cls, tmp_path):
    torch.manual_seed(1)
    obs = make_obs(64)
    model = cls(obs, GROUPS, "actor", 29)
    model.train()
    model.update_normalization(obs)  # non-trivial normaliser inside the graph
    model.eval()
    path = export_onnx(model, tmp_path / "policy.onnx", {"kp": [40.2, 0.1234567890123457], "robot": "g1"})

    test_obs = make_obs(3, seed=7)  # another batch size than the dummy input: batch is dynamic
    with torch.no_grad():
        actions = model(test_obs)
        predicted = model.predicted_states
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["history", "depth"]
    feeds = {"history": test_obs["policy"].reshape(3, 8, 96).numpy(), "depth": test_obs["depth"].numpy()}
    outputs = session.run(None, feeds)
    np.testing.assert_allclose(outputs[0], actions.numpy(), atol=1e-5, rtol=0)
    if cls is ParkourFormerActor:
        assert [o.name for o in session.get_outputs()] == ["actions", "predicted_states"]
        np.testing.assert_allclose(outputs[1], predicted.numpy(), atol=1e-5, rtol=0)
    else:
        assert [o.name for o in session.get_outputs()] == ["actions"]

    meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    assert json.loads(meta["kp"]) == [40.2, 0.1234567890123457]  # full precision, not rounded
    assert meta["robot"] == "g1" and meta["history_frames"] == "8" and meta["depth_shape"] == "1x18x32"
    assert meta["model_class"].endswith(cls.__name__)
    assert not list(tmp_path.glob("*.tmp"))


def test_normaliser_floor_bounds_the_gain_on_a_feature_constant_in_training():
    """vy is 0 all through training: a deploy-time 0.3 m/s must read ~1.5 sigma, not ~30."""
    from shared import policy_obs as pobs

    torch.manual_seed(0)
    obs = make_obs(256)
    hist = obs["policy"].view(256, 8, 96)
    vy = pobs.SLICES["velocity_command"].start + 1
    hist[..., vy] = 0.0
    model = TransformerActor(obs, GROUPS, "actor", 29)
    model.train()
    model.update_normalization(obs)
    assert float(model.obs_normalizer.std[vy]) == 0.0
    x = torch.zeros(1, 8, 96)
    x[..., vy] = 0.3
    out = model.normalize_history(x)[0, -1]
    floor = pobs.NORM_FLOOR["velocity_command"] * pobs.SCALES["velocity_command"]
    assert float(out[vy]) == pytest.approx(0.3 / floor, rel=1e-5)
    assert float(out[vy]) < 2.0            # rsl-rl's (std + 0.01) would give 30
    # a feature that did vary is normalised by its own std, unchanged by the floor
    j = pobs.SLICES["joint_pos"].start
    std = float(model.obs_normalizer.std[j])
    assert std > pobs.NORM_FLOOR["joint_pos"]
    x[..., j] = float(model.obs_normalizer.mean[j]) + std
    assert float(model.normalize_history(x)[0, -1, j]) == pytest.approx(1.0, rel=1e-4)


def test_without_future_prediction_has_no_head_and_acts_on_the_query_alone():
    # "w/o future prediction": no prediction head parameters, no ŝ, the action head on Q^L (2 x 128).
    torch.manual_seed(0)
    obs = make_obs()
    model = ParkourFormerActor(obs, GROUPS, "actor", 29, prediction_head=False)
    full = ParkourFormerActor(obs, GROUPS, "actor", 29)
    assert model.prediction_head is None and not model.predicts_future
    assert not any(name.startswith("prediction_head") for name, _ in model.named_parameters())
    assert model.action_head[0].in_features == 256
    head = sum(p.numel() for p in full.prediction_head.parameters())
    extra_action_in = (256 + 2 * 67 - 256) * full.action_head[0].out_features
    assert sum(p.numel() for p in full.parameters()) - sum(p.numel() for p in model.parameters()) == \
        head + extra_action_in
    assert model(obs, stochastic_output=True).shape == (N, 29) and model.predicted_states is None
    assert "predicted_states_layout" not in model.onnx_metadata()


def test_without_rgbd_depth_does_not_change_the_action(tmp_path):
    # "w/o RGB-D": no depth encoder, no depth group in the observation set, depth cannot move the action.
    torch.manual_seed(0)
    obs = make_obs()
    blind = ParkourFormerActor(obs, {"actor": ["policy"]}, "actor", 29, rgbd_query=False, conditional_ffn=False)
    assert blind.depth_encoder is None and blind.depth_group is None and not blind.uses_depth
    assert not any("depth" in name for name, _ in blind.named_parameters())
    other = obs.clone()
    other["depth"] = torch.rand(N, 1, 18, 32)
    with torch.no_grad():
        assert torch.equal(blind(obs), blind(other))
        assert blind.predicted_states.shape == (N, 2, 67)
    # the narrower variant (depth out of the query only) still reads depth through the FFN context
    narrow = ParkourFormerActor(obs, GROUPS, "actor", 29, rgbd_query=False)
    with torch.no_grad():
        assert not torch.allclose(narrow(obs), narrow(other))
    path = export_onnx(blind, tmp_path / "blind.onnx", {})
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["history"]


def test_gait_clock_frames_flow_from_the_train_config_to_the_onnx_graph(tmp_path):
    """env.gait.clock: train passes 98-feature frames to the actor, whose floor covers the phase and whose
    export takes history [B, 8, 98] and names gait_phase in its layout."""
    from shared import policy_obs as pobs
    from shared.config import build
    from stages.train.config import TrainConfig

    rl = build(TrainConfig, {"env": {"gait": {"clock": True}}}, "train").rsl_rl_cfg("m", "cpu")
    assert rl["actor"]["frame_dim"] == 98 == pobs.obs_dim(gait_clock=True)
    assert "frame_dim" not in build(TrainConfig, {}, "train").rsl_rl_cfg("m", "cpu")["actor"]
    torch.manual_seed(3)
    obs = make_obs(16)
    obs["policy"] = torch.randn(16, 8 * 98)
    model = ParkourFormerActor(obs, GROUPS, "actor", 29, frame_dim=98)
    floor = model.obs_normalizer.floor.flatten()
    assert floor.shape == (98,) and float(floor[-1]) == pytest.approx(pobs.NORM_FLOOR["gait_phase"])
    model.eval()
    path = export_onnx(model, tmp_path / "policy.onnx", {})
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    assert session.get_inputs()[0].shape[1:] == [8, 98]
    with torch.no_grad():
        actions = model(obs)
    out = session.run(None, {"history": obs["policy"].reshape(16, 8, 98).numpy(), "depth": obs["depth"].numpy()})
    np.testing.assert_allclose(out[0], actions.numpy(), atol=1e-5, rtol=0)
    meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    assert meta["policy_obs_layout"].endswith("gait_phase[96:98]")


def test_max_noise_std_caps_the_action_noise_of_a_resumed_policy():
    """model.max_noise_std reaches rsl-rl's std_range: a learned std above the cap acts at the cap."""
    from shared.config import build
    from stages.train.config import TrainConfig

    rl = build(TrainConfig, {"model": {"max_noise_std": 0.4}}, "train").rsl_rl_cfg("m", "cpu")
    assert list(rl["actor"]["distribution_cfg"]["std_range"]) == [1e-6, 0.4]
    assert "std_range" not in build(TrainConfig, {}, "train").rsl_rl_cfg("m", "cpu")["actor"]["distribution_cfg"]
    cls, kwargs = resolve_class({k: v for k, v in rl["actor"].items() if k not in ("frame_dim", "scan_shape")})
    model = cls(make_obs(), GROUPS, "actor", 29, **kwargs)
    with torch.no_grad():  # a checkpoint's std: one joint above the cap, one below
        model.distribution.std_param.copy_(torch.full((29,), 0.9))
        model.distribution.std_param[3] = 0.2
    model(make_obs(), stochastic_output=True)
    want = torch.full((N, 29), 0.4)
    want[:, 3] = 0.2
    torch.testing.assert_close(model.output_std, want)
    with pytest.raises(ConfigError, match=r"max_noise_std: must be > 0"):
        build(TrainConfig, {"model": {"max_noise_std": 0.0}}, "train")
