"""Teacher-student distillation (stages/distill_eval/dagger.py, student_runner.py, distill.py).

The DAgger loop runs on a recording stand-in env (rsl-rl's VecEnv contract with the ParkourEnv
groups): every visited state is labelled by the teacher, the env is stepped with the student's
(sampled) actions, or the teacher's with probability p; p anneals; a student checkpoint resumes;
the student's ONNX export matches torch; a teacher of another observation layout is refused.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from stages.distill_eval.distill import check_teacher_layout
from stages.distill_eval.distill_config import DistillConfig, TeacherProbSchedule
from stages.distill_eval.student_runner import StudentRunner

SCAN = (17, 11)
TINY_STUDENT = {"class_name": "shared.models.parkourformer:ParkourFormerActor", "num_layers": 1, "token_dim": 16,
                "num_heads": 2, "ffn_hidden_dim": 16, "context_dim": 8, "prediction_hidden_dims": [16],
                "action_hidden_dims": [16], "depth_encoder_cfg": {"channels": [4, 4, 4]},
                "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 0.1, "std_type": "scalar"}}
TEACHER = {"class_name": "shared.models.baselines:MLPActor", "hidden_dims": [32], "depth_token_dim": 8,
           "depth_encoder_cfg": {"channels": [4, 4, 4]}, "scan_shape": list(SCAN),
           "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 1.0, "std_type": "scalar"}}


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Tiny models: one thread is ~100x faster than two spinning on a shared 2-core machine."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


class RecordingEnv(VecEnv):
    """rsl-rl VecEnv with ParkourEnv's groups: random observations, every received action recorded."""

    def __init__(self, num_envs: int, seed: int = 0, episode_len: int = 5):
        self.num_envs, self.num_actions, self.max_episode_length = num_envs, 29, episode_len
        self.device, self.cfg = "cpu", {}
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long)
        self.g = torch.Generator().manual_seed(seed)
        self.actions: list[torch.Tensor] = []
        self.observed: list[TensorDict] = []
        self.obs = self._draw()
        self.type_id = torch.arange(num_envs) % 3

    def _draw(self) -> TensorDict:
        n, g = self.num_envs, self.g
        return TensorDict({"policy": torch.randn(n, 768, generator=g), "critic": torch.randn(n, 99, generator=g),
                           "height_scan": torch.randn(n, SCAN[0] * SCAN[1], generator=g) * 0.1 - 0.7,
                           "depth": torch.rand(n, 1, 18, 32, generator=g)}, batch_size=[n])

    def get_observations(self) -> TensorDict:
        return self.obs

    def step(self, actions: torch.Tensor):
        self.actions.append(actions.clone())
        self.observed.append(self.obs.clone())
        self.episode_length_buf += 1
        dones = self.episode_length_buf >= self.max_episode_length
        self.episode_length_buf[dones] = 0
        self.obs = self._draw()
        extras = {"time_outs": dones.clone(), "amp_terminal": torch.randn(self.num_envs, 67, generator=self.g)}
        return self.obs, torch.zeros(self.num_envs), dones.float(), extras


def make_runner(env: RecordingEnv, teacher_prob: dict, steps: int = 4, log_dir: str | None = None,
                prediction_loss_coef: float = 0.1, gradient_length: int = 2,
                learning_rate_schedule: list | None = None) -> StudentRunner:
    torch.manual_seed(0)
    cfg = {"num_steps_per_env": steps, "save_interval": 100,
           "obs_groups": {"student": ["policy", "depth"], "teacher": ["policy", "height_scan"]},
           "algorithm": {"class_name": "stages.distill_eval.dagger:DAgger", "gradient_length": gradient_length,
                         "learning_rate": 1e-3, "max_grad_norm": 1.0, "teacher_prob": teacher_prob,
                         "prediction_loss_coef": prediction_loss_coef, "seed": 0,
                         "learning_rate_schedule": learning_rate_schedule},
           "student": dict(TINY_STUDENT), "teacher": dict(TEACHER), "multi_gpu": None, "check_for_nan": True}
    runner = StudentRunner(env, cfg, log_dir=log_dir, device="cpu")
    runner.alg.teacher_loaded = True  # a fresh teacher: the tests check who acts and who labels, not skill
    runner.alg.terrain_of = lambda: env.type_id
    runner.alg.terrain_names = ("flat", "rough", "slope")
    return runner


def rollout(runner: StudentRunner, env: RecordingEnv, steps: int) -> tuple[list, list, list, list]:
    """rsl-rl's rollout loop with the teacher's and the student's outputs recorded by forward hooks."""
    alg = runner.alg
    teacher_out, student_out, teacher_acted = [], [], []
    h1 = alg.teacher.register_forward_hook(lambda m, a, out: teacher_out.append(out.clone()))
    h2 = alg.student.register_forward_hook(lambda m, a, out: student_out.append(out.clone()))
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(steps):
            actions = alg.act(obs)
            teacher_acted.append(alg.teacher_acted.clone())
            obs, rew, dones, extras = env.step(actions)
            alg.process_env_step(obs, rew, dones, extras)
    h1.remove()
    h2.remove()
    return teacher_out, student_out, teacher_acted, env.actions


def infer(model, obs: TensorDict) -> torch.Tensor:
    """The model's mean action on ``obs`` (observations from the env are inference tensors)."""
    with torch.inference_mode():
        return model(obs)


def test_dagger_teacher_labels_every_state_and_the_student_steps_the_env():
    env = RecordingEnv(6)
    runner = make_runner(env, {"start": 0.0, "end": 0.0, "anneal_iterations": 0})
    teacher_out, student_out, acted, sent = rollout(runner, env, 4)
    st = runner.alg.storage
    assert len(teacher_out) == len(student_out) == 4  # one teacher label and one student action per step
    for t in range(4):
        # the stored state is the one the env was in, and its label is the teacher's output on it
        assert torch.equal(st.observations[t]["policy"], env.observed[t]["policy"])
        assert torch.equal(st.privileged_actions[t], teacher_out[t])
        assert torch.equal(teacher_out[t], infer(runner.alg.teacher, env.observed[t]))  # the teacher's mean on that state
        # p = 0: the env was stepped with the student's sampled action, not the teacher's and not the mean
        assert not acted[t].any()
        assert torch.equal(sent[t], student_out[t])
        assert not torch.allclose(sent[t], teacher_out[t])
        mean = infer(runner.alg.student, env.observed[t])
        assert 0 < (sent[t] - mean).abs().max() < 1.0  # sampled around the mean with std 0.1
    losses = runner.alg.update()
    assert losses["behavior"] > 0 and losses["teacher_prob"] == 0.0 and losses["teacher_acted_fraction"] == 0.0
    assert {"action_gap_flat", "action_gap_rough", "action_gap_slope", "prediction"} <= set(losses)


@pytest.mark.parametrize("gradient_length", [1, 2, 4])
def test_dagger_takes_an_optimiser_step_every_gradient_length_steps(gradient_length):
    env = RecordingEnv(6)
    runner = make_runner(env, {"start": 0.0, "end": 0.0, "anneal_iterations": 0}, gradient_length=gradient_length)
    rollout(runner, env, 4)
    alg = runner.alg
    obs = alg.storage.observations[:gradient_length].clone()  # [k, N] the states of the first optimiser step
    labels = alg.storage.privileged_actions[:gradient_length].clone()
    reference = copy.deepcopy(alg.student)  # the student before the update, normaliser included
    grads, orig_step = [], alg.optimizer.step

    def step(*a, **k):
        grads.append({n: p.grad.clone() for n, p in alg.student.named_parameters() if p.grad is not None})
        return orig_step(*a, **k)

    alg.optimizer.step = step
    alg.prediction_loss_coef, alg.predicts = 0.0, False  # the action loss alone, to recompute it here
    alg.update()
    assert len(grads) == 4 // gradient_length
    # the first step's gradient is that of the summed per-step losses of its k states, clipped at 1.0
    loss = sum(torch.nn.functional.mse_loss(reference(obs[t]), labels[t]) for t in range(gradient_length))
    loss.backward()
    torch.nn.utils.clip_grad_norm_(reference.parameters(), 1.0)
    expected = {n: p.grad for n, p in reference.named_parameters() if p.grad is not None}
    assert expected.keys() == grads[0].keys()
    for n in expected:
        torch.testing.assert_close(grads[0][n], expected[n], rtol=1e-4, atol=1e-6)


def test_dagger_with_p_the_teacher_acts_with_probability_p():
    env = RecordingEnv(256)
    runner = make_runner(env, {"start": 0.5, "end": 0.5, "anneal_iterations": 0})
    teacher_out, student_out, acted, sent = rollout(runner, env, 4)
    acted = torch.stack(acted)  # [T, N]
    assert abs(acted.float().mean().item() - 0.5) < 0.06  # 1024 coin flips
    for t in range(4):
        a = acted[t]
        assert torch.equal(sent[t][a], teacher_out[t][a]) and torch.equal(sent[t][~a], student_out[t][~a])
        assert torch.equal(runner.alg.storage.privileged_actions[t], teacher_out[t])  # labelled either way
    env1 = RecordingEnv(8)
    r1 = make_runner(env1, {"start": 1.0, "end": 1.0, "anneal_iterations": 0})
    t1, _, _, s1 = rollout(r1, env1, 3)
    assert all(torch.equal(a, b) for a, b in zip(s1, t1, strict=True))  # p = 1: the teacher drives


def test_teacher_probability_anneals_as_configured():
    s = TeacherProbSchedule(start=0.8, end=0.0, anneal_iterations=4)
    assert [s.at(i) for i in range(6)] == pytest.approx([0.8, 0.6, 0.4, 0.2, 0.0, 0.0])
    assert TeacherProbSchedule(start=1.0, end=0.2, anneal_iterations=0).at(0) == 0.2
    with pytest.raises(Exception, match="start"):
        TeacherProbSchedule(start=1.5)
    # the algorithm follows the schedule per update (rollouts of iteration i use p(i))
    env = RecordingEnv(32)
    runner = make_runner(env, {"start": 1.0, "end": 0.0, "anneal_iterations": 2})
    seen = []
    for _ in range(3):
        _, _, acted, _ = rollout(runner, env, 4)
        seen.append((runner.alg.update()["teacher_prob"], torch.stack(acted).float().mean().item()))
    assert [p for p, _ in seen] == [1.0, 0.5, 0.0]
    assert seen[0][1] == 1.0 and seen[2][1] == 0.0 and 0.3 < seen[1][1] < 0.7  # 128 draws at p = 0.5


def test_the_learning_rate_follows_its_schedule_per_update():
    env = RecordingEnv(8)
    runner = make_runner(env, {"start": 0.0, "end": 0.0, "anneal_iterations": 0},
                         learning_rate_schedule=[[1, 1e-3], [3, 1e-4]])
    alg, stepped = runner.alg, []
    orig_step = alg.optimizer.step

    def step(*a, **k):
        stepped.append(alg.optimizer.param_groups[0]["lr"])
        return orig_step(*a, **k)

    alg.optimizer.step = step
    for _ in range(5):
        rollout(runner, env, 4)
        alg.update()
    # held at the first point, linear between the points, held after the last; 2 optimiser steps per update
    expected = [1e-3, 1e-3, 5.5e-4, 1e-4, 1e-4]
    assert stepped == pytest.approx([lr for lr in expected for _ in range(2)])
    assert alg.learning_rate == pytest.approx(1e-4)  # what rsl-rl's runner logs
    # without a schedule the constant rate stays
    plain = make_runner(RecordingEnv(8), {"start": 0.0, "end": 0.0, "anneal_iterations": 0})
    rollout(plain, plain.env, 4)
    plain.alg.update()
    assert plain.alg.optimizer.param_groups[0]["lr"] == 1e-3


def test_resume_from_a_student_checkpoint(tmp_path):
    env = RecordingEnv(8)
    runner = make_runner(env, {"start": 1.0, "end": 0.0, "anneal_iterations": 4}, log_dir=str(tmp_path))
    runner.learn(2)
    ckpt = tmp_path / "model_1.pt"
    assert ckpt.is_file()
    saved = torch.load(ckpt, weights_only=True)
    assert saved["iter"] == 1 and set(saved) >= {"student_state_dict", "teacher_state_dict", "actor_state_dict",
                                                  "optimizer_state_dict"}
    fresh = make_runner(RecordingEnv(8, seed=1), {"start": 1.0, "end": 0.0, "anneal_iterations": 4})
    fresh.alg.teacher_loaded = False
    fresh.load(str(ckpt))
    assert fresh.current_learning_iteration == 2 and fresh.alg.teacher_loaded
    for k, v in runner.alg.student.state_dict().items():
        assert torch.equal(fresh.alg.student.state_dict()[k], v), k
    assert fresh.alg.optimizer.state_dict()["state"]  # Adam moments restored
    probs = []
    orig = fresh.alg.update
    fresh.alg.update = lambda: (d := orig()) and probs.append(d["teacher_prob"]) or d
    fresh.learn(1)
    assert probs == [0.5]  # iteration 2 of a 4-iteration anneal from 1 to 0
    # a train checkpoint loads as the teacher only (iteration not taken over)
    teacher_ckpt = tmp_path / "teacher.pt"
    torch.save({"actor_state_dict": runner.alg.teacher.state_dict(), "iter": 7}, teacher_ckpt)
    other = make_runner(RecordingEnv(8), {"start": 1.0, "end": 0.0, "anneal_iterations": 4})
    other.alg.teacher_loaded = False
    other.load(str(teacher_ckpt))
    assert other.alg.teacher_loaded and other.current_learning_iteration == 0


def test_student_onnx_matches_torch(tmp_path):
    import onnxruntime as ort

    from shared.models import export_onnx

    env = RecordingEnv(16)
    runner = make_runner(env, {"start": 0.5, "end": 0.0, "anneal_iterations": 2})
    rollout(runner, env, 4)
    runner.alg.update()  # normaliser statistics and weights away from their init
    student = runner.alg.get_policy().eval()
    path = export_onnx(student, tmp_path / "policy.onnx", {"actor": "student"})
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    obs = RecordingEnv(32, seed=5).get_observations()
    with torch.inference_mode():
        want = student(obs).numpy()
        want_pred = student.predicted_states.numpy()
    got, got_pred = sess.run(["actions", "predicted_states"],
                             {"history": obs["policy"].reshape(32, 8, 96).numpy(), "depth": obs["depth"].numpy()})
    assert np.abs(got - want).max() < 1e-5 and np.abs(got_pred - want_pred).max() < 1e-5
    assert [i.name for i in sess.get_inputs()] == ["history", "depth"]


def _teacher_cfg(groups: list[str], scan: list[int] | None) -> dict:
    return {"stage": {}, "rsl_rl": {"obs_groups": {"actor": groups},
                                    "actor": {**TEACHER, "scan_shape": scan}}}


def test_a_teacher_with_another_observation_layout_is_refused(tmp_path):
    obs = RecordingEnv(4).get_observations()
    where = tmp_path / "train_cfg.json"
    assert check_teacher_layout(_teacher_cfg(["policy", "height_scan"], list(SCAN)), obs, where) == \
        ["policy", "height_scan"]
    with pytest.raises(ValueError, match=r"train_cfg.json: teacher observation group 'height_scan' was trained on "
                                         r"a \[9, 6\] scan grid, the distillation env gives \[N, 187\]"):
        check_teacher_layout(_teacher_cfg(["policy", "height_scan"], [9, 6]), obs, where)
    with pytest.raises(ValueError, match="teacher observation group 'terrain_points' is not among"):
        check_teacher_layout(_teacher_cfg(["policy", "terrain_points"], list(SCAN)), obs, where)
    with pytest.raises(ValueError, match="teacher observation group 'depth'"):
        check_teacher_layout(_teacher_cfg(["policy", "depth"], None), obs, where)
    # the model's own check names the group too (a scan grid that does not fit the group's width)
    from shared.models.baselines import MLPActor

    with pytest.raises(ValueError, match=r"group 'height_scan' is \[N, 187\], expected the height scan \[N, 54\]"):
        MLPActor(obs, {"teacher": ["policy", "height_scan"]}, "teacher", 29, scan_shape=[9, 6])


def test_distill_config_refuses_bad_values():
    with pytest.raises(Exception, match="gradient_length"):
        DistillConfig(num_steps_per_env=24, gradient_length=5)
    with pytest.raises(Exception, match="depth.enabled"):
        from shared.sim.config import DepthConfig

        DistillConfig(depth=DepthConfig(enabled=False))
    with pytest.raises(Exception, match="teacher"):
        DistillConfig(teacher="/abs/teacher.pt")
    with pytest.raises(Exception, match="learning_rate_schedule"):
        DistillConfig(learning_rate_schedule=((300, 1e-3), (200, 1e-4)))
    with pytest.raises(Exception, match="learning_rate_schedule"):
        DistillConfig(learning_rate_schedule=((200, 1e-3), (300, 0.0)))


# ------------------------------------------------------------------ multi-GPU reduction (gloo on CPU)
def _reduce_worker(rank: int, world: int, port: int, queue) -> None:
    import os

    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    torch.set_num_threads(1)
    torch.distributed.init_process_group("gloo", rank=rank, world_size=world)
    try:
        env = RecordingEnv(4)
        runner = make_runner(env, {"start": 0.0, "end": 0.0, "anneal_iterations": 0})  # seeded: same weights
        alg = runner.alg
        alg.is_multi_gpu, alg.gpu_world_size = True, world
        for p in alg.student.parameters():
            p.grad = torch.full_like(p, float(rank + 1))
        alg.reduce_parameters()
        head = torch.cat([p.grad.flatten() for p in alg.student.prediction_head.parameters()])
        enc = torch.cat([p.grad.flatten() for p in alg.student.depth_encoder.parameters()])
        queue.put((rank, head.min().item(), head.max().item(), enc.min().item(), enc.max().item()))
    finally:
        torch.distributed.destroy_process_group()


def test_multi_gpu_reduction_averages_the_whole_student_incl_prediction_head():
    import os

    import torch.multiprocessing as mp

    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    port = 29700 + os.getpid() % 1000
    procs = [ctx.Process(target=_reduce_worker, args=(r, 2, port, queue)) for r in range(2)]
    for p in procs:
        p.start()
    results = sorted(queue.get(timeout=120) for _ in procs)
    for p in procs:
        p.join(timeout=60)
        assert p.exitcode == 0
    for _, head_min, head_max, enc_min, enc_max in results:
        assert head_min == head_max == pytest.approx(1.5)  # mean of 1 and 2
        assert enc_min == enc_max == pytest.approx(1.5)


def test_the_teacher_train_config_reads_the_height_scan_and_renders_no_depth():
    from shared.config import build
    from stages.train.config import TrainConfig

    cfg = build(TrainConfig, {"model": {"actor": "moe", "perception": "height_scan"},
                              "env": {"depth": {"enabled": False},
                                      "observations": {"height_scan": {"size_x": 1.2, "resolution": 0.2}}}}, "train")
    rl = cfg.rsl_rl_cfg("motions.parquet", "cpu")
    assert rl["obs_groups"]["actor"] == ["policy", "height_scan"]
    assert rl["actor"]["scan_shape"] == [7, 6]  # 1.2 m / 0.2 + 1 along x, 1.0 m / 0.2 + 1 along y
    with pytest.raises(Exception, match=r"train.model.perception: .*env.depth.enabled: false"):
        build(TrainConfig, {"model": {"perception": "height_scan"}}, "train")
    depth = build(TrainConfig, {}, "train").rsl_rl_cfg("m", "cpu")
    assert depth["obs_groups"]["actor"] == ["policy", "depth"] and "scan_shape" not in depth["actor"]


def test_the_student_frames_carry_the_gait_phase_when_the_teacher_env_observes_it():
    from shared import policy_obs
    from stages.distill_eval.distill import rsl_rl_cfg

    actor = {"class_name": "shared.models.mlp:MLPActor"}
    clocked = rsl_rl_cfg(DistillConfig(), actor, ["policy", "height_scan"], gait_clock=True)
    assert clocked["student"]["frame_dim"] == policy_obs.obs_dim(gait_clock=True) == policy_obs.OBS_DIM + 2
    assert "frame_dim" not in rsl_rl_cfg(DistillConfig(), actor, ["policy", "height_scan"])["student"]
    assert clocked["obs_groups"] == {"student": ["policy", "depth"], "teacher": ["policy", "height_scan"]}


def test_dagger_updates_move_the_student_toward_the_teacher():
    env = RecordingEnv(32)
    runner = make_runner(env, {"start": 0.0, "end": 0.0, "anneal_iterations": 0}, prediction_loss_coef=0.0)
    losses = []
    for _ in range(20):
        rollout(runner, env, 4)
        losses.append(runner.alg.update()["behavior"])
    # fresh random states every step: the loss is measured before each update, on states not yet trained on
    assert np.mean(losses[-3:]) < 0.75 * losses[0], losses
