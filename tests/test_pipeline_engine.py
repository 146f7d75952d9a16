"""The pipeline engine on a small fixture pipeline (alpha -> beta -> gamma, plus a file dep)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pipeline_cli import copy_fixture, pipeline, ran


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    return copy_fixture(tmp_path)


def status(repo: Path) -> dict:
    return json.loads(pipeline(repo, "status", "--json").stdout)["stages"]


def edit_yaml(repo: Path, old: str, new: str) -> None:
    p = repo / "pipeline.yaml"
    text = p.read_text()
    assert old in text, old
    p.write_text(text.replace(old, new, 1))


# --------------------------------------------------------------------------- selection


def test_first_run_then_noop(repo: Path) -> None:
    assert set(status(repo)[s]["state"] for s in ("alpha", "beta", "gamma")) == {"missing"}
    assert ran(pipeline(repo, "run")) == ["alpha", "beta", "gamma"]
    assert (repo / "artifacts/gamma/report.txt").read_text() == "6.0 hello\n"
    assert (repo / "artifacts/alpha/log.txt").is_file()
    assert all(s["state"] == "up-to-date" for s in status(repo).values())
    assert ran(pipeline(repo, "run")) == []
    lock = json.loads((repo / "pipeline.lock").read_text())["stages"]
    rec = lock["alpha"]
    assert rec["params"]["n"] == 4 and rec["profile"] == "cpu"
    assert rec["outs"]["artifacts/alpha/parts"]["nfiles"] == 4
    assert set(rec["packages"]) >= {"torch", "mujoco", "numpy"}
    assert rec["duration_s"] >= 0 and "fx/alpha/stage.py" in rec["code"]["files"]
    assert lock["gamma"]["deps"]["data/input.txt"]["size"] == 6


def test_param_change_reruns_only_that_stage_and_downstream(repo: Path) -> None:
    pipeline(repo, "run")
    edit_yaml(repo, "  beta:\n    entry: fx.beta.stage:run\n",
              "  beta:\n    entry: fx.beta.stage:run\n    params:\n      offset: 1.5\n")
    st = status(repo)
    assert st["alpha"]["state"] == "up-to-date"
    assert st["beta"]["state"] == "stale"
    assert "param beta.offset: 0.0 -> 1.5" in st["beta"]["reasons"]
    assert st["gamma"]["state"] == "stale" and "upstream stage beta is stale" in st["gamma"]["reasons"]
    assert ran(pipeline(repo, "run")) == ["beta", "gamma"]
    assert (repo / "artifacts/gamma/report.txt").read_text() == "7.5 hello\n"


def test_to_runs_target_and_stale_upstream_only(repo: Path) -> None:
    pipeline(repo, "run")
    edit_yaml(repo, "n: 4", "n: 5")
    assert ran(pipeline(repo, "run", "--to", "beta")) == ["alpha", "beta"]
    st = status(repo)
    assert st["gamma"]["state"] == "stale"
    assert "dep artifacts/beta/sum.txt (output of stage beta) changed" in st["gamma"]["reasons"]


def test_named_stage_runs_it_then_stale_downstream(repo: Path) -> None:
    pipeline(repo, "run")
    assert ran(pipeline(repo, "run", "beta")) == []  # nothing stale
    (repo / "data/input.txt").write_text("world\n")
    assert ran(pipeline(repo, "run", "alpha")) == ["gamma"]  # alpha up-to-date; gamma's file dep changed
    assert (repo / "artifacts/gamma/report.txt").read_text() == "6.0 world\n"


def test_code_change_triggers_rerun(repo: Path) -> None:
    pipeline(repo, "run")
    beta = repo / "fx/beta/stage.py"
    beta.write_text(beta.read_text() + "\n# a comment changes the code hash\n")
    st = status(repo)
    assert st["beta"]["state"] == "stale"
    assert any(r.startswith("code changed: fx/beta/stage.py") for r in st["beta"]["reasons"])
    assert st["alpha"]["state"] == "up-to-date"
    # beta's output bytes are unchanged, so gamma stays up-to-date once beta has rerun (dvc semantics)
    assert ran(pipeline(repo, "run")) == ["beta"]


def test_imported_library_module_is_part_of_the_code_hash(repo: Path) -> None:
    pipeline(repo, "run")
    lock = json.loads((repo / "pipeline.lock").read_text())["stages"]
    assert "fxlib/arith.py" in lock["beta"]["code"]["files"]
    assert "fxlib/arith.py" not in lock["alpha"]["code"]["files"]
    (repo / "fxlib/unused.py").write_text("X = 1\n")
    assert all(s["state"] == "up-to-date" for s in status(repo).values())
    arith = repo / "fxlib/arith.py"
    arith.write_text(arith.read_text().replace("+ offset", "+ offset + 1"))
    st = status(repo)
    assert st["alpha"]["state"] == "up-to-date"
    assert st["beta"]["reasons"] == ["code changed: fxlib/arith.py"]
    assert ran(pipeline(repo, "run")) == ["beta", "gamma"]
    assert (repo / "artifacts/gamma/report.txt").read_text() == "7.0 hello\n"


def test_force(repo: Path) -> None:
    pipeline(repo, "run")
    assert ran(pipeline(repo, "run", "--force", "beta")) == ["beta", "gamma"]
    assert ran(pipeline(repo, "run", "--force")) == ["alpha", "beta", "gamma"]
    assert ran(pipeline(repo, "run", "--force", "--to", "beta")) == ["alpha", "beta"]


def test_profile_and_set_override(repo: Path) -> None:
    pipeline(repo, "run", "--profile", "smoke")
    assert (repo / "artifacts/alpha/numbers.txt").read_text().split()[:-1] == ["0.0", "1.0"]
    st = status(repo)  # default profile (cpu) differs
    assert "profile: smoke -> cpu" in st["alpha"]["reasons"]
    assert "param alpha.n: 2 -> 4" in st["alpha"]["reasons"]
    pipeline(repo, "run", "-s", "alpha.scale=2.5e-1", "-s", "alpha.label=zz")
    assert (repo / "artifacts/alpha/numbers.txt").read_text().split() == ["0.0", "0.25", "0.5", "0.75", "zz"]


# --------------------------------------------------------------------------- status reasons, verify


def test_modified_and_missing_outputs(repo: Path) -> None:
    pipeline(repo, "run")
    (repo / "artifacts/beta/sum.txt").write_text("999\n")
    st = status(repo)
    assert st["beta"]["state"] == "stale"
    assert "output artifacts/beta/sum.txt was modified" in st["beta"]["reasons"]
    (repo / "artifacts/alpha/parts/p1.txt").unlink()
    st = status(repo)
    assert "output artifacts/alpha/parts was modified" in st["alpha"]["reasons"]
    shutil.rmtree(repo / "artifacts/gamma")
    st = status(repo)
    assert st["gamma"]["state"] == "missing"
    assert "output artifacts/gamma/report.txt is missing" in st["gamma"]["reasons"]
    text = pipeline(repo, "status").stdout
    assert "gamma: missing" in text and "beta: stale" in text


def test_verify_names_tampered_files(repo: Path) -> None:
    pipeline(repo, "run")
    assert "all artifacts match" in pipeline(repo, "verify").stdout
    p = repo / "artifacts/alpha/parts/p2.txt"
    st = p.stat()
    p.write_text("9.0\n")  # same size; restore the mtime so only a real rehash can notice
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns))
    (repo / "artifacts/gamma/report.txt").write_text("forged\n")
    out = pipeline(repo, "verify", check=1).stderr
    assert "artifacts/alpha/parts/p2.txt: content hash mismatch" in out
    assert "artifacts/gamma/report.txt: content hash mismatch" in out
    assert "artifacts/beta" not in out


def test_failure_keeps_previous_outputs_and_names_log(repo: Path) -> None:
    pipeline(repo, "run")
    before = (repo / "artifacts/alpha/numbers.txt").read_text()
    proc = pipeline(repo, "run", "-s", "alpha.fail=true", check=1)
    assert "stage alpha failed: exited with code 1" in proc.stderr
    assert "log: artifacts/alpha/log.txt" in proc.stderr
    assert "alpha was told to fail" in (repo / "artifacts/alpha/log.txt").read_text()
    assert (repo / "artifacts/alpha/numbers.txt").read_text() == before
    tmp = repo / "artifacts/.tmp"
    assert not tmp.exists() or not list(tmp.iterdir()), list(tmp.iterdir())
    pipeline(repo, "verify")


# --------------------------------------------------------------------------- kill -9, concurrency


def _start_slow(repo: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "shared.pipeline.cli", "-C", str(repo), "run",
                             "-s", "alpha.sleep_s=60", *extra], cwd=repo,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def _wait_for_partial(repo: Path, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if any(p.read_text() == "partial\n" for p in (repo / "artifacts/.tmp").glob("alpha-*/numbers.txt")):
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError("the slow stage never started")


@pytest.mark.parametrize("had_outputs", [True, False])
def test_kill9_mid_stage_leaves_no_mix_and_recovers(repo: Path, had_outputs: bool) -> None:
    if had_outputs:
        pipeline(repo, "run")
        good = (repo / "artifacts/alpha/numbers.txt").read_text()
    proc = _start_slow(repo, "-s", "alpha.n=6")
    _wait_for_partial(repo, proc)
    worker = subprocess.run(["pgrep", "-f", f"shared.pipeline.worker {repo}"], capture_output=True, text=True)
    assert worker.stdout.split(), "the stage's worker process was not found"
    proc.send_signal(signal.SIGKILL)  # the engine alone; its worker must die with it
    proc.wait()
    time.sleep(0.5)
    for pid in worker.stdout.split():
        assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text().lower()
    if had_outputs:
        assert (repo / "artifacts/alpha/numbers.txt").read_text() == good
        assert sorted(p.name for p in (repo / "artifacts/alpha/parts").iterdir()) == [f"p{i}.txt" for i in range(4)]
        pipeline(repo, "verify")
        assert ran(pipeline(repo, "run")) == []
    else:
        assert not (repo / "artifacts/alpha/numbers.txt").exists()
        assert status(repo)["alpha"]["state"] == "missing"
        assert ran(pipeline(repo, "run")) == ["alpha", "beta", "gamma"]
    assert not (repo / "artifacts/.tmp").exists() or not list((repo / "artifacts/.tmp").iterdir())


def test_second_run_refused_naming_pid(repo: Path) -> None:
    proc = _start_slow(repo)
    try:
        _wait_for_partial(repo, proc)
        second = pipeline(repo, "run", "gamma", check=1)
        assert f"PID {proc.pid} holds" in second.stderr
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def test_lock_of_dead_pid_is_taken_over(repo: Path) -> None:
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (repo / ".pipeline").mkdir()
    (repo / ".pipeline/run.lock").write_text(f"{dead.pid}\n")
    proc = pipeline(repo, "run")
    assert f"taking over the run lock left by dead PID {dead.pid}" in proc.stderr + proc.stdout
    assert ran(proc) == ["alpha", "beta", "gamma"]


# --------------------------------------------------------------------------- bad input: exit 2, nothing run


BAD_SPECS = [
    ("profiles:\n  smoke:\n    alpha: {n: 2}\n", "profiles:\n  smoke:\n    delta: {n: 2}\n",
     "pipeline.yaml:25: profiles.smoke.delta: unknown stage 'delta'"),
    ("      - artifacts/alpha/numbers.txt\n    outs:\n      - artifacts/beta/sum.txt",
     "      - artifacts/alpha/nope.txt\n    outs:\n      - artifacts/beta/sum.txt",
     "unknown dep 'artifacts/alpha/nope.txt'"),
    ("    params:\n      n: 4\n", "    params:\n      n: 4\n    deps:\n      - artifacts/gamma/report.txt\n",
     "dependency cycle among stages"),
    ("entry: fx.beta.stage:run", "entry: fx.nosuch.stage:run", "stages.beta.entry: entry 'fx.nosuch.stage:run' does not import"),
    ("entry: fx.beta.stage:run", "entry: fx.beta.stage:walk", "has no function 'walk'"),
    ("      - artifacts/beta/sum.txt", "      - results/sum.txt", "pipeline.yaml:15: stages.beta.outs[0]: out 'results/sum.txt' must lie under artifacts/beta/"),
    ("      - artifacts/beta/sum.txt", "      - artifacts/alpha/sum.txt", "must lie under artifacts/beta/"),
    ("      n: 4\n", "      n: four\n", "pipeline.yaml:6: stages.alpha.params.n: expected int, got 'four'"),
    ("      n: 4\n", "      n: 4\n      m: 1\n", "pipeline.yaml:7: stages.alpha.params.m: unknown key for AlphaConfig"),
    ("    alpha: {n: 2}", "    alpha: {n: 2, sclae: 1.0}", "profiles.smoke.alpha.sclae: unknown key"),
    ("    alpha: {n: 8}", "    alpha: {n: 8, fail: maybe}", "profiles.paper.alpha.fail: expected bool, got 'maybe'"),
]


@pytest.mark.parametrize("old,new,message", BAD_SPECS, ids=[m[:40] for *_, m in BAD_SPECS])
def test_bad_pipeline_yaml_exits_2_and_names_key(repo: Path, old: str, new: str, message: str) -> None:
    edit_yaml(repo, old, new)
    proc = pipeline(repo, "run", check=2)
    assert message in proc.stderr, proc.stderr
    assert not (repo / "artifacts").exists() and not (repo / "pipeline.lock").exists()


@pytest.mark.parametrize("args,message", [
    (["-s", "alpha.bogus=1"], "-s alpha.bogus: unknown key for AlphaConfig"),
    (["-s", "alpha.n=1.5"], "-s alpha.n: expected int, got 1.5"),
    (["-s", "zeta.n=1"], "-s: unknown stage 'zeta'"),
    (["-s", "alpha"], "expected stage.key=value"),
    (["--to", "omega"], "--to: unknown stage 'omega'"),
    (["omega"], "pipeline run: unknown stage 'omega'"),
    (["--profile", "huge"], "--profile: unknown profile 'huge'"),
])
def test_bad_cli_input_exits_2(repo: Path, args: list[str], message: str) -> None:
    proc = pipeline(repo, "run", *args, check=2)
    assert message in proc.stderr, proc.stderr
    assert not (repo / "artifacts").exists()


def test_dag_text_and_mermaid(repo: Path) -> None:
    text = pipeline(repo, "dag").stdout
    assert "beta  <- alpha" in text and "gamma  <- beta" in text and "alpha  <- (source)" in text
    mer = pipeline(repo, "dag", "--mermaid").stdout
    assert mer.startswith("flowchart TD") and "alpha --> beta" in mer and "beta --> gamma" in mer


def test_run_help_documents_semantics(repo: Path) -> None:
    out = pipeline(repo, "run", "--help").stdout
    assert "dvc repro" in out and "--to" in out and "--force" in out and "downstream" in out
