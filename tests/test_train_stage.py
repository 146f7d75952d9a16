"""The train stage end to end: a smoke run through the real pipeline, then resume and bad input."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import onnx
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from shared.config import ConfigError, build
from stages.train.config import TrainConfig
from stages.train.stage import _evaluation_report, select_tiles

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def repo(tmp_path_factory) -> Path:
    """A copy of the project (code + pipeline.yaml) where the smoke pipeline has run up to train."""
    dst = tmp_path_factory.mktemp("train") / "repo"
    shutil.copytree(ROOT, dst, ignore=shutil.ignore_patterns(
        ".venv", ".git", "artifacts", ".pipeline", "pipeline.lock", "__pycache__", ".pytest_cache", "*.egg-info"))
    proc = subprocess.run([sys.executable, "-m", "shared.pipeline.cli", "-C", str(dst), "run", "-p", "smoke",
                           "--to", "train@parkourformer"], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return dst


def test_smoke_run_writes_checkpoints_and_finite_metrics(repo: Path) -> None:
    out = repo / "artifacts/train/parkourformer"
    ckpts = sorted((out / "checkpoints").glob("model_*.pt"))
    assert [c.name for c in ckpts] == ["model_0.pt", "model_1.pt"]
    saved = torch.load(ckpts[-1], weights_only=True)
    assert saved["iter"] == 1 and "discriminator_state_dict" in saved and "actor_state_dict" in saved

    metrics = pq.read_table(out / "metrics.parquet")
    assert metrics["iteration"].to_pylist() == [0, 1]
    for col in ("Loss/surrogate", "Loss/value", "Loss/prediction", "Loss/amp", "Loss/disc_reference",
                "Train/mean_episode_length", "reward/track_lin_vel", "reward/termination", "curriculum/mean_level",
                "curriculum/command_level", "metrics/tracking_vel", "metrics/single_stance", "Loss/disc_accuracy",
                "Loss/style_reward",
                "Loss/grad_norm_surrogate", "Loss/grad_norm_prediction"):
        assert col in metrics.column_names, col
    losses = [c for c in metrics.column_names if c.startswith("Loss/")]
    assert all(math.isfinite(v) for c in losses for v in metrics[c].to_pylist()), losses
    assert (out / "curves.png").stat().st_size > 10_000
    assert list((out / "tensorboard").glob("events.out.tfevents.*"))

    model = onnx.load(out / "policy.onnx")
    meta = {p.key: p.value for p in model.metadata_props}
    assert json.loads(meta["joint_names"])[0] == "left_hip_pitch_joint"
    assert len(json.loads(meta["kp"])) == 29 and json.loads(meta["control_dt"]) == 0.02
    envelope = json.loads(meta["command_envelope"])
    assert envelope["lin_vel_x"][0] < envelope["lin_vel_x"][1] and "yaw_rate" in envelope
    assert saved["infos"]["command_envelope"]["lin_vel_x"] == envelope["lin_vel_x"]
    cfg = json.loads((out / "train_cfg.json").read_text())
    assert cfg["rsl_rl"]["algorithm"]["class_name"].endswith("JointPPO")

    report = json.loads((out / "evaluation.json").read_text())
    assert report["first_iteration"] == 0 and report["last_iteration"] == 1 and report["steps"] == 10
    tiles = pq.read_table(out / "train_tiles.parquet")
    aliases = {"rough_ground": "rough", "climb_slope": "slope"}
    types = {aliases.get(t, t) for t in tiles["type"].to_pylist()} | {"flat", "all"}
    for t in types:  # flat fields: mean action plain, sampled actions with _sampled
        for metric in ("survival", "speed_ratio", "yaw_rate_error", "tracking", "distance", "single_stance"):
            assert math.isfinite(report[f"{metric}_{t}"]) and math.isfinite(report[f"{metric}_{t}_sampled"]), (metric, t)
        assert 0 <= report[f"survival_{t}"] <= 1 and 0 <= report[f"single_stance_{t}"] <= 1
    # the turn probe: each held command's heading rate and the yaw-following summary, both modes
    for suffix in ("", "_sampled"):
        for name in ("straight", "walk_left", "walk_right", "spin_left", "spin_right"):
            assert math.isfinite(report[f"heading_rate_{name}{suffix}"]), (name, suffix)
        assert math.isfinite(report[f"yaw_following{suffix}"])
    turn = report["deterministic"]["turn"]["after"]
    assert [r["name"] for r in turn] == ["straight", "walk_left", "walk_right", "spin_left", "spin_right"]
    assert turn[1]["command"] == [0.5, 0.0, 0.5] and turn[1]["heading_rate"] == report["heading_rate_walk_left"]
    assert len(report["stochastic"]["turn"]["before"]) == 5
    # the stop probe: walk 40% of the 10 steps, stop, stand the rest; the share standing per schedule
    for suffix in ("", "_sampled"):
        for name in ("walk", "abrupt", "ramp"):
            assert 0 <= report[f"stop_survival_{name}{suffix}"] <= 1, (name, suffix)
    stop = report["deterministic"]["stop"]["after"]
    assert [r["schedule"] for r in stop] == ["walk", "abrupt", "ramp"] and all(r["envs"] == 4 for r in stop)
    assert stop[1]["walk_s"] == pytest.approx(0.08) and stop[1]["stand_s"] == pytest.approx(0.12)
    assert report["stop_survival_abrupt"] == stop[1]["alive_at_end"] / stop[1]["alive_at_stop"]
    assert len(report["stochastic"]["stop"]["before"]) == 3
    for mode in ("deterministic", "stochastic"):
        before, after = report[mode]["before"], report[mode]["after"]
        assert set(before) == set(after) and "flat" in after
        assert after["all"]["episode_length_steps"] <= 10
        assert report["speed_ratio_flat" + ("" if mode == "deterministic" else "_sampled")] == \
            after["flat"]["speed_ratio"]


def test_evaluate_checkpoint_repeats_the_stage_evaluation_of_that_iteration(repo: Path) -> None:
    """The standalone protocol on the run's last checkpoint gives evaluation.json's figures, field for field."""
    out = repo / "artifacts/train/parkourformer"
    report = json.loads((out / "evaluation.json").read_text())
    dst = repo / "artifacts/eval_model_1.json"
    proc = subprocess.run([sys.executable, "-m", "stages.train.evaluate_checkpoint",
                           str(out / "checkpoints/model_1.pt"), "--json", str(dst)],
                          cwd=repo, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "train: evaluation at model_1.pt (deterministic) all" in proc.stdout
    got = json.loads(dst.read_text())
    assert got["steps"] == report["steps"] == 10
    figures = {k: v for k, v in report.items() if k.startswith(("survival_", "speed_ratio_", "tracking_",
                                                                  "heading_rate_", "yaw_following",
                                                                  "stop_survival_"))}
    assert len(figures) > 30 and {k: got[k] for k in figures} == figures


def test_resume_continues_from_checkpoint(repo: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "shared.pipeline.cli", "-C", str(repo), "run", "-p", "smoke",
                           "train@parkourformer", "-s",
                           "train@parkourformer.resume_from=artifacts/train/parkourformer/checkpoints/model_1.pt",
                           "-s", "train@parkourformer.phase={start_iteration: 3, rewards: {alive: 1.5}}"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    log = (repo / "artifacts/train/parkourformer/log.txt").read_text()
    assert "resumed from artifacts/train/parkourformer/checkpoints/model_1.pt at iteration 2" in log
    # the phase begins after iteration 2's update, before iteration 3's rollout, and only once
    assert log.count("train: phase from iteration") == 1 and "train: phase from iteration 3: alive 1.5" in log
    metrics = pq.read_table(repo / "artifacts/train/parkourformer/metrics.parquet")
    assert metrics["iteration"].to_pylist() == [2, 3]
    assert sorted(p.name for p in (repo / "artifacts/train/parkourformer/checkpoints").glob("model_*.pt")) == \
        ["model_2.pt", "model_3.pt"]


@pytest.mark.parametrize("params,message", [
    ({"resume_from": "/etc/passwd"}, "resume_from: must be a path under artifacts/"),
    ({"resume_from": "artifacts/../x.pt"}, "resume_from: must be a path under artifacts/"),
    ({"model": {"actor": "lstm"}}, "train.model.actor: expected one of"),
    ({"iterations": 0}, "iterations: must be >= 1"),
    ({"ppo": {"learning_rate": -1.0}}, "learning_rate: must be > 0"),
    ({"evaluation": {"steps": 1001}}, "evaluation.steps: must be <= the episode length (1000 steps)"),
    ({"evaluation": {"modes": ["greedy"]}}, "train.evaluation.modes"),
    ({"evaluation": {"turn_envs": -1}}, "train.evaluation.turn_envs: must be >= 0"),
    ({"evaluation": {"stop_envs": -1}}, "train.evaluation.stop_envs: must be >= 0"),
])
def test_bad_config_names_the_field(params: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        build(TrainConfig, params, "train")


def test_select_tiles_filters_and_renumbers(tmp_path: Path) -> None:
    rows = [(r, c, t) for c, t in enumerate(["Boxes", "Rough ground", "Up Stairs"]) for r in range(4)]
    src = tmp_path / "tiles.parquet"
    pq.write_table(pa.table({"row": [r for r, _, _ in rows], "col": [c for _, c, _ in rows],
                             "type": [t for _, _, t in rows]}), src)
    dst = tmp_path / "out.parquet"
    assert select_tiles(src, dst, ("Rough ground", "Up Stairs"), 1) == 4
    t = pq.read_table(dst)
    assert sorted(set(t["col"].to_pylist())) == [0, 1] and max(t["row"].to_pylist()) == 1
    with pytest.raises(ValueError, match=r"train.terrain_types: unknown type\(s\) \['Gaps'\]"):
        select_tiles(src, dst, ("Gaps",), None)


def test_evaluation_off_still_writes_the_declared_report() -> None:
    """evaluation.json is a declared out: with steps 0 it holds the iterations and no modes."""
    assert _evaluation_report({}, {}, 0, 9, 0) == {"first_iteration": 0, "last_iteration": 9, "steps": 0}


def test_onnx_export_is_not_switchable() -> None:
    """policy.onnx is a declared out, so there is no switch that would make the stage fail."""
    with pytest.raises(ConfigError, match="export_onnx"):
        build(TrainConfig, {"export_onnx": False}, "train")


def test_warm_start_runs_before_ppo_and_reports(repo: Path) -> None:
    key = "train@parkourformer.warm_start"
    proc = subprocess.run([sys.executable, "-m", "shared.pipeline.cli", "-C", str(repo), "run", "-p", "smoke",
                           "train@parkourformer", "-s", f"{key}.enabled=true", "-s", f"{key}.steps=4",
                           "-s", f"{key}.num_envs=4"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    log = (repo / "artifacts/train/parkourformer/log.txt").read_text()
    assert log.index("train: warm start") < log.index("Learning iteration")
    report = json.loads((repo / "artifacts/train/parkourformer/evaluation.json").read_text())
    assert report["warm_start_samples"] == 16.0 and math.isfinite(report["warm_start_action_mse_last"])


def test_evaluation_json_writes_null_for_a_figure_of_no_env():
    """NaN (e.g. yaw_following when every probe env fell) becomes null, so evaluation.json is strict JSON."""
    from stages.train.evaluate_checkpoint import nan_to_null

    doc = nan_to_null({"yaw_following": float("nan"), "rates": [0.5, float("-inf")], "mode": {"n": 4, "x": 1.5}})
    assert doc == {"yaw_following": None, "rates": [0.5, None], "mode": {"n": 4, "x": 1.5}}
    assert json.loads(json.dumps(doc, allow_nan=False)) == doc
