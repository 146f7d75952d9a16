"""Teacher -> student -> three-way evaluation through the real pipeline (smoke profile, ~2 min on 2 cores):
`pipeline run --to distill_eval` trains train@teacher on the height scan, distils the depth student and
evaluates teacher and student; the directly trained ParkourFormer is an optional dep, so its row is added
by the next run once train@parkourformer is built."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import pyarrow.parquet as pq
import pytest
import torch

from shared import g1

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def test_smoke_pipeline_trains_a_teacher_distils_a_student_and_evaluates_all_three(tmp_path) -> None:
    dst = tmp_path / "repo"
    shutil.copytree(ROOT, dst, ignore=shutil.ignore_patterns(
        ".venv", ".git", "artifacts", ".pipeline", "pipeline.lock", "__pycache__", ".pytest_cache", "*.egg-info"))
    proc = subprocess.run([sys.executable, "-m", "shared.pipeline.cli", "-C", str(dst), "run", "-p", "smoke",
                           "--to", "distill_eval"], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    ran = (proc.stdout + proc.stderr)
    for stage in ("train@teacher", "distill", "distill_eval"):
        assert f"{stage}: done" in ran, stage
    assert "evaluate: done" not in ran and "deploy: done" not in ran  # not upstream of distill_eval
    assert "train@parkourformer" not in ran  # an optional dep: not trained for distill_eval
    direct = "artifacts/train/parkourformer/checkpoints"
    assert (f"parkourformer (direct): {direct} absent, row skipped; run `pipeline run --to train@parkourformer` "
            "to add it") in (dst / "artifacts/distill_eval/log.txt").read_text()
    ev = pq.read_table(dst / "artifacts/distill_eval/eval.parquet").to_pylist()
    assert {r["model"] for r in ev} == {"teacher (height scan)", "student (distilled)"}
    lock = json.loads((dst / "pipeline.lock").read_text())["stages"]["distill_eval"]
    assert lock["optional_deps"][direct] == {"absent": True}

    # once train@parkourformer is built, distill_eval is stale and its next run adds the row
    proc = subprocess.run([sys.executable, "-m", "shared.pipeline.cli", "-C", str(dst), "run", "-p", "smoke",
                           "--to", "train@parkourformer"], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    status = subprocess.run([sys.executable, "-m", "shared.pipeline.cli", "-C", str(dst), "status", "-p", "smoke",
                             "--json"], capture_output=True, text=True, timeout=300)
    st = json.loads(status.stdout)["stages"]["distill_eval"]
    assert st["state"] == "stale"
    assert f"optional dep {direct} (output of stage train@parkourformer) appeared" in st["reasons"]
    proc = subprocess.run([sys.executable, "-m", "shared.pipeline.cli", "-C", str(dst), "run", "-p", "smoke",
                           "--to", "distill_eval"], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "ran 1 stage(s): distill_eval" in proc.stderr, proc.stderr[-2000:]

    # the teacher read the height scan and rendered no depth
    teacher_cfg = json.loads((dst / "artifacts/train/teacher/train_cfg.json").read_text())
    assert teacher_cfg["rsl_rl"]["obs_groups"]["actor"] == ["policy", "height_scan"]
    assert teacher_cfg["stage"]["env"]["depth"]["enabled"] is False
    assert teacher_cfg["rsl_rl"]["actor"]["scan_shape"] == [17, 11]
    # smoke's teacher trains on the pyramidal friction cone (cpu's on the elliptic): its student and both
    # evaluations inherit it
    assert teacher_cfg["stage"]["env"]["friction_cone"] == "pyramidal"
    student_cfg = json.loads((dst / "artifacts/distill/train_cfg.json").read_text())
    assert student_cfg["stage"]["env"]["friction_cone"] == "pyramidal"

    out = dst / "artifacts/distill"
    m = pq.read_table(out / "distill_metrics.parquet").to_pylist()
    assert [r["iteration"] for r in m] == [0, 1, 2]
    assert [r["teacher_prob"] for r in m] == pytest.approx([1.0, 0.5, 0.0])  # smoke: annealed over 2 iterations
    assert [r["teacher_acted_fraction"] for r in m] == pytest.approx([1.0, m[1]["teacher_acted_fraction"], 0.0])
    assert all(r["behavior"] > 0 for r in m)
    gaps = [k for k in m[0] if k.startswith("action_gap_")]
    assert {"action_gap_rough_ground", "action_gap_climb_slope"} <= set(gaps)
    ckpt = torch.load(out / "checkpoints/model_2.pt", weights_only=True)
    assert set(ckpt) >= {"student_state_dict", "teacher_state_dict", "actor_state_dict", "iter"}
    assert (out / "distill_curves.png").stat().st_size > 1000
    meta = {p.key: p.value for p in onnx.load(str(out / "policy.onnx")).metadata_props}
    assert meta["inputs"] == "history, depth" and "kp" in meta and json.loads(meta["control_dt"]) == 0.02
    # the smoke teacher, like cpu's, drives the 12 leg joints: so does its student, and its export says so
    legs = [n for n in g1.JOINT_NAMES if n.split("_")[1] in ("hip", "knee", "ankle")]
    assert teacher_cfg["stage"]["env"]["action_joints"] and json.loads(meta["action_joints"]) == legs
    out_shape = [d.dim_value for d in onnx.load(str(out / "policy.onnx")).graph.output[0].type.tensor_type.shape.dim]
    assert out_shape[1:] == [12]

    ev = pq.read_table(dst / "artifacts/distill_eval/eval.parquet").to_pylist()
    models = {r["model"]: r["perception"] for r in ev}
    assert models == {"teacher (height scan)": "height_scan", "student (distilled)": "depth",
                      "parkourformer (direct)": "depth"}
    assert len(ev) == 3 * 2 * 9  # 3 policies x 2 noise settings x 9 types x row 0 x 1 episode
    assert {r["model"]: r["friction_cone"] for r in ev} == {
        "teacher (height scan)": "pyramidal", "student (distilled)": "pyramidal", "parkourformer (direct)": "elliptic"}
    # no depth noise reaches the teacher: its clean and train episodes are the same, simulated once
    t = {(r["terrain_type"], r["noise"]): r["distance"] for r in ev if r["model"] == "teacher (height scan)"}
    assert all(np.isclose(t[(ty, "clean")], t[(ty, "train")]) for ty, _ in t)
    log = (dst / "artifacts/distill_eval/log.txt").read_text()
    assert "teacher (height scan), noise train: renders no depth, the episodes of noise clean" in log
    assert log.count("noise train: 9 episodes of 9 cells") == 2  # the student's and parkourformer's rollouts
    md = (dst / "artifacts/distill_eval/tables.md").read_text()
    for row in ("| teacher (height scan) |", "| student (distilled) |", "| parkourformer (direct) |",
                "privileged height scan instead of depth: teacher (height scan)",
                "pyramidal friction cone, as trained: student (distilled), teacher (height scan); the other rows",
                "## Success rate (%) per depth-noise setting: student (distilled)"):
        assert row in md, row

    # resume from the student checkpoint: iteration 3 follows 2, the teacher and p's schedule carry on
    proc = subprocess.run([sys.executable, "-m", "shared.pipeline.cli", "-C", str(dst), "run", "-p", "smoke",
                           "--to", "distill", "-s", "distill.resume_from=artifacts/distill/checkpoints/model_2.pt",
                           "-s", "distill.iterations=1"], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "resumed from artifacts/distill/checkpoints/model_2.pt at iteration 3" in (out / "log.txt").read_text()
    m = pq.read_table(out / "distill_metrics.parquet").to_pylist()
    assert [r["iteration"] for r in m] == [3] and m[0]["teacher_prob"] == 0.0
    resumed = torch.load(out / "checkpoints/model_3.pt", weights_only=True)
    assert resumed["iter"] == 3
    assert all(torch.equal(resumed["teacher_state_dict"][k], v) for k, v in ckpt["teacher_state_dict"].items())

    # the torchrun entry (one process here): the same stage outside the engine, params as pipeline.yaml resolves
    alone = tmp_path / "standalone"
    proc = subprocess.run([sys.executable, "-m", "stages.distill_eval.distill_main", "-p", "smoke", "-s", "iterations=1",
                           "--out", str(alone)], capture_output=True, text=True, timeout=600, cwd=dst)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert (alone / "policy.onnx").is_file() and (alone / "checkpoints/model_0.pt").is_file()
    bad = subprocess.run([sys.executable, "-m", "stages.distill_eval.distill_main", "-p", "smoke", "-s", "iterations=0",
                          "--out", str(tmp_path / "bad")], capture_output=True, text=True, timeout=120, cwd=dst)
    assert bad.returncode == 2 and "distill.iterations" in bad.stderr
