"""The evaluation harness through the real pipeline (smoke profile): the evaluate stage (what `make run` builds)
on the train stage's checkpoint and ONNX export."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def test_smoke_pipeline_evaluates_the_trained_checkpoint_and_its_onnx(tmp_path) -> None:
    dst = tmp_path / "repo"
    shutil.copytree(ROOT, dst, ignore=shutil.ignore_patterns(
        ".venv", ".git", "artifacts", ".pipeline", "pipeline.lock", "__pycache__", ".pytest_cache", "*.egg-info"))
    proc = subprocess.run([sys.executable, "-m", "shared.pipeline.cli", "-C", str(dst), "run", "-p", "smoke",
                           "--to", "evaluate"], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    out = dst / "artifacts/evaluate"
    t = pq.read_table(out / "eval.parquet")
    assert t.num_rows == 2 * 4 * 9 * 2  # 2 policies x 4 noise settings x 9 types x 2 rows x 1 episode
    rows = t.to_pylist()
    assert {r["policy_file"] for r in rows} == {"model_1.pt", "policy.onnx"}
    pt = [r for r in rows if r["model"] == "smoke_pt"]
    ox = [r for r in rows if r["model"] == "smoke_onnx"]
    # the trained checkpoint and its export act alike on the same episodes
    for a, b in zip(pt, ox, strict=True):
        assert (a["terrain_type"], a["row"], a["noise"]) == (b["terrain_type"], b["row"], b["noise"])
        assert a["duration_s"] == b["duration_s"] and abs(a["distance"] - b["distance"]) < 1e-3
    md = (out / "tables.md").read_text()
    assert "| smoke_pt |" in md and "## Table 3" in md and "latency:100" in md
    for name in ("success_heatmap.png", "noise_sweep.png", "trajectories.png", "rollouts.mcap", "tables.csv"):
        assert (out / name).stat().st_size > 1000, name
    status = subprocess.run([sys.executable, "-m", "shared.pipeline.cli", "-C", str(dst), "status", "-p", "smoke"],
                            capture_output=True, text=True, timeout=300)
    assert "evaluate: up-to-date" in status.stdout, status.stdout
