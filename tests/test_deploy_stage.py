"""The deploy stage end to end: `pipeline run --to deploy` with a policy that stands (bundle published)
and one that falls (the stage fails naming why, nothing published), require_sim2sim=false, --live refusal,
and the runtime from a venv with only '.[robot]' against the sim bridge."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from deploy_policies import export_policy

from stages.deploy.runtime.bundle import load_bundle

ROOT = Path(__file__).resolve().parents[1]
# The gate on a 2-core machine shared with training runs: shorter, and looser on deadlines than the
# defaults (5 ms, 2%), which the stage keeps for the real run.
GATE = ["-s", "deploy.gate.policy_s=3", "-s", "deploy.gate.deadline_ms=20", "-s", "deploy.gate.max_late_fraction=0.3",
        "-s", "deploy.gate.min_policy_fraction=0.5", "-s", "deploy.ramp_s=1.0",
        "-s", "deploy.gate.terrain_types=[up_stairs]"]


@pytest.fixture(scope="module")
def repo(tmp_path_factory) -> Path:
    """A copy of the project whose pipeline.yaml holds the real deploy stage alone (train is not rerun)."""
    dst = tmp_path_factory.mktemp("deploy") / "repo"
    shutil.copytree(ROOT, dst, ignore=shutil.ignore_patterns(
        ".venv", ".git", "artifacts", ".pipeline", "pipeline.lock", "__pycache__", ".pytest_cache", "*.egg-info"))
    spec = yaml.safe_load((ROOT / "pipeline.yaml").read_text())
    spec["stages"] = {"deploy": spec["stages"]["deploy"]}
    spec.pop("default_targets", None)  # they name stages this copy leaves out
    spec["profiles"] = {k: {"deploy": v["deploy"]} for k, v in spec["profiles"].items() if "deploy" in v}
    (dst / "pipeline.yaml").write_text(yaml.safe_dump(spec))
    (dst / "artifacts" / "train" / "parkourformer").mkdir(parents=True)
    (dst / "artifacts" / "train" / "parkourformer" / "train_cfg.json").write_text(json.dumps({"stage": {"env": {"action_clip": 50.0}}}))
    # a one-row terrain_gen grid of small tiles: its tiles file stands in for train's train_tiles.parquet
    tg = dst / "artifacts" / "terrain_gen"
    p = subprocess.run([sys.executable, "-m", "stages.terrain_gen", "--out", str(tg), "--set", "num_rows=1",
                        "--set", "tile_size=4.0", "--set", "border_width=1.0", "--set", "platforms={platform: 1.0, tread: 0.5}",
                        "--set", "gaps={platform: 1.0}", "--set", "boxes={size: [0.4, 0.8], count: 8}",
                        "--set", "obstacles={count: 25}"], capture_output=True, text=True, timeout=300, cwd=dst)
    assert p.returncode == 0, p.stderr[-2000:]
    shutil.copy(tg / "tiles.parquet", dst / "artifacts" / "train" / "parkourformer" / "train_tiles.parquet")
    return dst


def _run(repo: Path, kind: str, *extra: str) -> subprocess.CompletedProcess:
    export_policy(repo / "artifacts" / "train" / "parkourformer" / "policy.onnx", kind=kind)
    return subprocess.run([sys.executable, "-m", "shared.pipeline.cli", "-C", str(repo), "run", "--to", "deploy",
                           *GATE, *extra], capture_output=True, text=True, timeout=400)


def test_standing_policy_passes_the_gate_and_is_published(repo: Path) -> None:
    p = _run(repo, "stand")
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    bundle = repo / "artifacts" / "deploy" / "bundle"
    b = load_bundle(bundle)  # verifies the manifest
    assert sorted(f.name for f in bundle.iterdir()) == ["README.md", "bundle.yaml", "manifest.json", "policy.onnx",
                                                        "sim2sim.json"]
    gate = json.loads((bundle / "sim2sim.json").read_text())
    run = gate["runs"][0]
    assert gate["passed"] and gate["reason"] == "" and run["terrain"] == "flat"
    assert [r["terrain"].split(" ")[0] for r in gate["runs"]] == ["flat", "up_stairs"]
    assert gate["runs"][1]["passed"] and gate["runs"][1]["bridge"]["terrain"] == "up_stairs row 0"
    assert not run["bridge"]["fell"] and run["bridge"]["min_height"] > 0.6 and run["bridge"]["bad_crc"] == 0
    assert run["runtime"]["policy_steps"] >= 75 and run["runtime"]["trips"] == []
    assert [t["to"] for t in run["runtime"]["transitions"]] == ["ramp", "stand", "policy", "damping"]
    assert b.action_clip == 50.0  # from train_cfg.json
    prov = b.doc["provenance"]["artifacts"]
    assert set(prov) == {"artifacts/train/parkourformer/policy.onnx", "artifacts/train/parkourformer/train_cfg.json",
                         "artifacts/terrain_gen/terrain.npz", "artifacts/train/parkourformer/train_tiles.parquet"}
    assert all(len(r["blake3"]) == 64 for r in prov.values())
    assert (repo / "artifacts" / "deploy" / "gate" / "flat_runtime.log").is_file()
    readme = (bundle / "README.md").read_text()
    assert "pip install '.[robot]'" in readme and "python -m stages.deploy.runtime bundle --live" in readme
    lock = json.loads((repo / "pipeline.lock").read_text())
    assert "artifacts/deploy/bundle" in lock["stages"]["deploy"]["outs"]


def test_falling_policy_fails_the_stage_naming_why(repo: Path) -> None:
    before = sorted((repo / "artifacts" / "deploy" / "bundle").iterdir()) if (
        repo / "artifacts" / "deploy" / "bundle").is_dir() else []
    p = _run(repo, "fall")
    assert p.returncode != 0
    out = p.stdout + p.stderr
    assert "sim-to-sim gate failed on flat" in out
    assert ("robot fell" in out) or ("safety trip" in out), out[-2000:]
    log = (repo / "artifacts" / "deploy" / "log.txt").read_text()
    assert "deploy: sim-to-sim gate failed:" in log
    # the previous (standing) bundle is untouched: nothing of the failed run was published
    after = sorted((repo / "artifacts" / "deploy" / "bundle").iterdir()) if before else []
    assert after == before
    if before:
        assert json.loads((repo / "artifacts" / "deploy" / "bundle" / "sim2sim.json").read_text())["passed"]


def test_failed_gate_publishes_when_not_required_and_live_is_refused(repo: Path) -> None:
    p = _run(repo, "fall", "-s", "deploy.require_sim2sim=false")
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    bundle = repo / "artifacts" / "deploy" / "bundle"
    gate = json.loads((bundle / "sim2sim.json").read_text())
    assert gate["passed"] is False and gate["reason"]
    load_bundle(bundle)
    r = subprocess.run([sys.executable, "-m", "stages.deploy.runtime", str(bundle), "--live", "--interface", "lo"],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 3
    assert "refusing --live" in r.stderr and "failed its sim-to-sim gate" in r.stderr


def test_standalone_cli_writes_atomically_and_refuses_bad_input(tmp_path: Path) -> None:
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not onnx")
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "stages.deploy", "--policy", str(bad), "--out", str(out)],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert p.returncode == 1 and "bad.onnx: not a readable ONNX model" in p.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == [bad]  # no half-written bundle
    p = subprocess.run([sys.executable, "-m", "stages.deploy", "--policy", str(bad), "--out", str(out),
                        "--set", "gate.policy_s=-1"], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert p.returncode == 2 and "deploy.gate.policy_s: must be > 0" in p.stderr


@pytest.mark.slow
def test_robot_only_venv_runs_the_runtime_against_the_bridge(tmp_path: Path, repo: Path) -> None:
    """A second machine-like check: a fresh venv with only pip install '.[robot]' (no torch, no MuJoCo)."""
    venv = tmp_path / "robot"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    src = tmp_path / "src"  # a copy: a non-editable install builds inside the source tree
    shutil.copytree(repo, src, ignore=shutil.ignore_patterns("artifacts", "pipeline.lock", ".pipeline"))
    pip = subprocess.run([str(py), "-m", "pip", "install", "-q", f"{src}[robot]"], capture_output=True, text=True,
                         timeout=900)
    assert pip.returncode == 0, pip.stderr[-2000:]
    probe = subprocess.run([str(py), "-c", "import importlib.util as u; print([m for m in ('torch', 'mujoco', 'pinocchio') "
                            "if u.find_spec(m)])"], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert probe.stdout.strip() == "[]"
    p = _run(repo, "stand", "-s", f"deploy.gate.runtime_python={py}")
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    gate = json.loads((repo / "artifacts" / "deploy" / "bundle" / "sim2sim.json").read_text())
    assert gate["passed"] and gate["runs"][0]["runtime"]["policy_steps"] >= 75


def test_gate_fails_a_policy_that_walks_on_under_the_zero_command() -> None:
    """gate.max_stand_travel_m: falls catch nothing of a robot that steps in place and walks off."""
    from shared.config import ConfigError, build
    from stages.deploy.config import GateConfig
    from stages.deploy.gate import _judge

    cfg = GateConfig(policy_s=2.0)
    rt = {"trips": [], "policy_steps": 100, "late_steps": 0, "transitions": []}

    def bridge(travel: float) -> dict:
        return {"fell": False, "bad_crc": 0, "bad_mode_machine": 0, "travel_m": travel}

    assert _judge(bridge(0.3), rt, 0, 0, {}, cfg) is None
    reason = _judge(bridge(3.04), rt, 0, 0, {}, cfg)
    assert reason == ("robot walked on under the zero command: the pelvis ended 3.04 m from where the policy "
                      "took it (gate.max_stand_travel_m 2.0)")
    assert _judge(bridge(3.04), rt, 0, 0, {}, GateConfig(policy_s=2.0, command=(0.5, 0.0, 0.0))) is None  # a walk
    assert _judge(bridge(3.04), rt, 0, 0, {}, GateConfig(policy_s=2.0, max_stand_travel_m=None)) is None
    with pytest.raises(ConfigError, match="max_stand_travel_m: must be > 0"):
        build(GateConfig, {"max_stand_travel_m": 0.0})
