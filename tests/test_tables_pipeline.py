"""`pipeline run --to tables -p smoke`: every train instance, then Tables 1-3 and the dynamics figure;
a rerun runs nothing, one instance's param change reruns it and the tables only."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import time
from csv import reader
from pathlib import Path

import pyarrow.parquet as pq
import pytest

ROOT = Path(__file__).resolve().parents[1]
INSTANCES = ["parkourformer", "mlp", "moe", "transformer", "no_mse", "no_rgbd", "no_rgbd_query", "no_future"]


def pipeline(repo: Path, *args: str) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "shared.pipeline.cli", "-C", str(repo), *args],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return proc


def ran(proc: subprocess.CompletedProcess) -> list[str]:
    line = next(x for x in proc.stderr.replace("\n", " ").split("ran ")[1:] if "stage(s)" in x)
    return [s.strip() for s in line.split(":", 1)[1].split(",")] if ":" in line.split("stage(s)")[1][:2] else []


def test_real_dag_shows_the_matrix() -> None:
    mer = pipeline(ROOT, "dag", "--mermaid").stdout
    assert 'subgraph train_matrix["train (matrix)"]' in mer
    for inst in INSTANCES:
        assert f'train__{inst}["train@{inst}"]' in mer and f"train__{inst} --> tables" in mer
    assert "train__parkourformer --> deploy" in mer and "train__mlp --> deploy" not in mer


@pytest.mark.slow
def test_smoke_tables_end_to_end_then_noop_then_one_instance(tmp_path: Path) -> None:
    dst = tmp_path / "repo"
    shutil.copytree(ROOT, dst, ignore=shutil.ignore_patterns(
        ".venv", ".git", "artifacts", ".pipeline", "pipeline.lock", "__pycache__", ".pytest_cache", "*.egg-info"))
    spec = dst / "pipeline.yaml"
    # train's own before/after evaluation is not what this test is about: 8 instances without it
    spec.write_text(spec.read_text().replace("evaluation: {steps: 10, episodes: 1}", "evaluation: {steps: 0}"))
    t0 = time.monotonic()
    first = pipeline(dst, "run", "-p", "smoke", "--to", "tables")
    print(f"smoke --to tables: {time.monotonic() - t0:.0f} s")
    assert ran(first) == ["motion_retarget", "terrain_gen", *(f"train@{i}" for i in INSTANCES), "tables"]
    out = dst / "artifacts/tables"
    md = (out / "tables.md").read_text()
    for table in ("Table 1", "Table 2", "Table 3"):
        assert f"## {table}" in md
    t1 = md.split("## Table 1")[1].split("## Table 2")[0]
    t3 = md.split("## Table 3")[1].split("## Survival")[0]
    rows1 = [x.split(" | ")[0] for x in t1.splitlines() if x.startswith("| ") and "---" not in x][1:]
    rows3 = [x.split(" | ")[0] for x in t3.splitlines() if x.startswith("| ") and "---" not in x][1:]
    assert rows1 == ["| 1-MLP(w/o MoE)", "| 4-MLP(MoE)", "| Vanilla Transformer", "| Ours(ParkourFormer)"]
    assert rows3 == ["| Ours(ParkourFormer)", "| w/o supervise signal(MSE)", "| w/o RGB-D Query",
                     "| w/o RGB-D in the query only", "| w/o future prediction"]
    assert "| Model/Terrain | Boxes | Walk Over Obstacles |" in t1 and "(9) |" in t1  # 9 episodes in the mean
    ep = pq.read_table(out / "eval.parquet")
    tex = (out / "tables.tex").read_text()
    assert tex.count("\\begin{tabular}{lcccccccccc}") == 2 and "\\begin{tabular}{lcc}" in tex
    assert "w/o future prediction &" in tex and "\\scriptsize[" in tex
    csv = (out / "tables.csv").read_text().splitlines()
    # Tables 1-3, then survival, progress and the speed after the goal for each of the 8 instances once
    # (ParkourFormer is in 1 and 3)
    assert csv[0] == "table,model,column,value,low,high,episodes"
    assert len(csv) == 1 + 4 * 10 + 4 * 2 + 5 * 10 + 3 * 8 * 10
    surv = [r for r in reader(csv) if r[0] == "survival"]
    prog = [r for r in reader(csv) if r[0] == "progress_m"]
    assert len({r[1] for r in surv}) == len({r[1] for r in prog}) == 8
    assert all(0.0 <= float(r[3]) <= 100.0 and r[6] == ("9" if r[2] == "mean" else "1") for r in surv)
    # the progress table's mean is the mean of the episodes' progress (the csv keeps 6 significant digits)
    by_model = {m: [r["progress"] for r in ep.to_pylist() if r["model"] == m] for m in INSTANCES}
    means = {r[1]: float(r[3]) for r in prog if r[2] == "mean"}
    label = {"mlp": "1-MLP(w/o MoE)", "parkourformer": "Ours(ParkourFormer)"}
    for key, name in label.items():
        assert means[name] == pytest.approx(sum(by_model[key]) / 9, rel=1e-5, abs=1e-6)
    assert "## Survival (%) to the timeout" in md and "## Progress toward the goal (m)" in md
    # the speed after the goal counts only the episodes that arrived (NaN otherwise)
    walk = [r for r in reader(csv) if r[0] == "speed_after_goal_m_per_s"]
    assert len({r[1] for r in walk}) == 8 and "## Speed after the goal (m/s)" in md
    for key, name in label.items():
        arrived = sum(not math.isnan(r["speed_after_goal"]) for r in ep.to_pylist() if r["model"] == key)
        assert next(int(r[6]) for r in walk if r[1] == name and r[2] == "mean") == arrived
    assert sorted(set(ep["model"].to_pylist())) == sorted(INSTANCES) and ep.num_rows == 8 * 9
    # every instance ran the same cells and seeds
    cells = {m: sorted((r["terrain_type"], r["row"], r["seed"]) for r in ep.to_pylist() if r["model"] == m)
             for m in INSTANCES}
    assert all(c == cells["parkourformer"] for c in cells.values())
    assert (out / "training_dynamics.png").stat().st_size > 10_000
    # the ablations are what they say
    cfgs = {i: json.loads((dst / f"artifacts/train/{i}/train_cfg.json").read_text()) for i in INSTANCES}
    assert cfgs["no_mse"]["stage"]["prediction"]["loss_coef"] == 0.0
    assert cfgs["no_rgbd"]["rsl_rl"]["obs_groups"]["actor"] == ["policy"]
    assert cfgs["no_future"]["rsl_rl"]["actor"]["prediction_head"] is False
    assert cfgs["no_future"]["stage"]["amp"]["window_future"] is False
    assert "Loss/prediction" not in pq.read_table(dst / "artifacts/train/no_future/metrics.parquet").column_names

    assert ran(pipeline(dst, "run", "-p", "smoke", "--to", "tables")) == []
    text = spec.read_text()
    spec.write_text(text.replace("mlp: {model: {actor: mlp}}", "mlp: {model: {actor: mlp}, seed: 1}"))
    status = json.loads(pipeline(dst, "status", "-p", "smoke", "--json").stdout)["stages"]
    assert status["train@mlp"]["reasons"] == ["param train@mlp.seed: 0 -> 1"]
    assert ran(pipeline(dst, "run", "-p", "smoke", "--to", "tables")) == ["train@mlp", "tables"]


def test_every_param_of_the_real_pipeline_validates_without_torch() -> None:
    # config classes are found from each entry's source; none of them pulls torch, MuJoCo or numba
    code = ("import sys\nfrom pathlib import Path\nfrom shared.pipeline import spec\n"
            f"s = spec.load(Path({str(ROOT / 'pipeline.yaml')!r}), import_entries=True)\n"
            "print(sorted(m for m in ('torch', 'mujoco', 'numba', 'rsl_rl') if m in sys.modules))\n"
            "print(sorted({st.config_cls.__name__ for st in s.stages.values()}))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    heavy, classes = proc.stdout.splitlines()
    assert heavy == "[]"
    assert classes == str(sorted(["CompareConfig", "DeployConfig", "DistillConfig", "DistillEvalConfig", "RetargetConfig",
                                  "TerrainGenConfig", "TrainConfig"]))
