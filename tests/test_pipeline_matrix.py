"""Matrix stages, default targets, the no-op fast path and status of a run in progress, on the fixture
pipeline with beta as a 3-instance matrix (tests/fixtures/pipeline/matrix.yaml)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pipeline_cli import copy_fixture, pipeline, ran

SUMS = "sums\nhalf 6.5\nthree 6.0\n"


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    return copy_fixture(tmp_path, "matrix.yaml")


def status(repo: Path, *args: str) -> dict:
    return json.loads(pipeline(repo, "status", "--json", *args).stdout)["stages"]


def edit_yaml(repo: Path, old: str, new: str) -> None:
    p = repo / "pipeline.yaml"
    text = p.read_text()
    assert old in text, old
    p.write_text(text.replace(old, new, 1))


def test_instances_have_own_outputs_lock_entries_and_params(repo: Path) -> None:
    st = status(repo)
    assert list(st) == ["alpha", "beta@zero", "beta@half", "beta@two", "gamma", "report"]
    # a plain run builds the default targets only (gamma and its upstream), not every instance
    assert ran(pipeline(repo, "run")) == ["alpha", "beta@zero", "gamma"]
    assert ran(pipeline(repo, "run", "--to", "report")) == ["beta@half", "beta@two", "report"]
    for inst, total in (("zero", 6.0), ("half", 6.5), ("two", 8.0)):
        assert (repo / f"artifacts/beta/{inst}/sum.txt").read_text() == f"{total}\n"
        assert (repo / f"artifacts/beta/{inst}/log.txt").is_file()
    assert (repo / "artifacts/report/all.txt").read_text() == "sums\nhalf 6.5\ntwo 8.0\nzero 6.0\n"
    lock = json.loads((repo / "pipeline.lock").read_text())["stages"]
    assert lock["beta@half"]["params"]["offset"] == 0.5
    assert list(lock["beta@half"]["outs"]) == ["artifacts/beta/half/sum.txt"]
    assert set(lock["report"]["deps"]) == {f"artifacts/beta/{i}/sum.txt" for i in ("zero", "half", "two")}
    assert ran(pipeline(repo, "run", "--to", "report")) == []
    pipeline(repo, "verify")


def test_one_instance_param_change_reruns_only_it_and_downstream(repo: Path) -> None:
    pipeline(repo, "run", "--to", "report")
    pipeline(repo, "run")
    edit_yaml(repo, "half: {offset: 0.5}", "half: {offset: 1.5}")
    st = status(repo)
    assert st["beta@half"]["state"] == "stale"
    assert "param beta@half.offset: 0.5 -> 1.5" in st["beta@half"]["reasons"]
    assert st["beta@zero"]["state"] == st["beta@two"]["state"] == st["gamma"]["state"] == "up-to-date"
    assert "upstream stage beta@half is stale" in st["report"]["reasons"]
    assert ran(pipeline(repo, "run", "--to", "report")) == ["beta@half", "report"]
    assert "half 7.5" in (repo / "artifacts/report/all.txt").read_text()


def test_run_instance_matrix_name_force_and_instance_profile(repo: Path) -> None:
    proc = pipeline(repo, "run", "beta@two")
    assert ran(proc) == ["alpha", "beta@two"]  # report also needs beta@zero and beta@half: skipped
    assert "report: skipped (upstream beta@zero, beta@half never built" in proc.stderr
    assert (repo / "artifacts/beta/two/sum.txt").read_text() == "8.0\n"
    assert not (repo / "artifacts/beta/zero").exists()
    # a matrix name stands for every instance: named, its stale downstream follows
    assert ran(pipeline(repo, "run", "beta")) == ["beta@zero", "beta@half", "gamma", "report"]
    assert ran(pipeline(repo, "run", "--force", "--to", "beta")) == ["alpha", "beta@zero", "beta@half", "beta@two"]
    # profiles and -s reach one instance (stage@key) or all of them (stage)
    pipeline(repo, "run", "-p", "smoke", "--to", "beta")
    assert (repo / "artifacts/beta/two/sum.txt").read_text() == "4.0\n"  # n=2: 0+1, offset 3
    assert (repo / "artifacts/beta/half/sum.txt").read_text() == "1.5\n"
    pipeline(repo, "run", "--to", "beta@zero", "-s", "beta.offset=10")
    assert (repo / "artifacts/beta/zero/sum.txt").read_text() == "16.0\n"


def test_dag_and_mermaid_show_instances(repo: Path) -> None:
    text = pipeline(repo, "dag").stdout
    assert "beta@half  <- alpha" in text and "report  <- beta@zero, beta@half, beta@two" in text
    assert "-> artifacts/beta/half/sum.txt" in text
    mer = pipeline(repo, "dag", "--mermaid").stdout
    assert 'subgraph beta_matrix["beta (matrix)"]' in mer and 'beta__half["beta@half"]' in mer
    assert "alpha --> beta__two" in mer and "beta__two --> report" in mer and "beta__zero --> gamma" in mer


BAD_MATRIX = [
    ("      half: {offset: 0.5}\n", "      half: {offset: 0.5}\n      half: {offset: 0.7}\n",
     "pipeline.yaml:16: duplicate key 'half'"),
    ("      half: {offset: 0.5}", "      half: {offest: 0.5}",
     "pipeline.yaml:15: stages.beta.matrix.half.offest: unknown key for BetaConfig"),
    ("      half: {offset: 0.5}", "      half: {offset: big}", "pipeline.yaml:15: stages.beta.matrix.half.offset: expected float"),
    ("      half: {offset: 0.5}", "      a/b: {offset: 0.5}", "pipeline.yaml:15: stages.beta.matrix.a/b: instance name 'a/b' is not a valid path part"),
    ("      half: {offset: 0.5}", "      ..: {offset: 0.5}", "instance name '..' is not a valid path part"),
    ("    matrix:\n", "    matrix: [zero]\n    unused:\n", "stages.beta.unused: unknown key"),
    ("      - artifacts/beta/*/sum.txt", "      - artifacts/gamma/*/report.txt", "'gamma' is not a matrix stage"),
    ("    beta@two: {offset: 3.0}", "    beta@four: {offset: 3.0}", "profiles.smoke.beta@four: unknown stage 'beta@four'"),
    ("    beta@two: {offset: 3.0}", "    beta@two: {offset: true}", "profiles.smoke.beta@two.offset: expected float"),
    ("default_targets: [gamma]", "default_targets: [delta]", "pipeline.yaml:2: default_targets: unknown stage 'delta'"),
]


@pytest.mark.parametrize("old,new,message", BAD_MATRIX, ids=[m[-40:] for *_, m in BAD_MATRIX])
def test_bad_matrix_exits_2_naming_the_line(repo: Path, old: str, new: str, message: str) -> None:
    edit_yaml(repo, old, new)
    proc = pipeline(repo, "run", check=2)
    assert message in proc.stderr, proc.stderr
    assert not (repo / "artifacts").exists() and not (repo / "pipeline.lock").exists()


def test_bad_instance_on_cli_exits_2(repo: Path) -> None:
    assert "unknown stage 'beta@nine'" in pipeline(repo, "run", "beta@nine", check=2).stderr
    assert "-s beta@half.bogus: unknown key" in pipeline(repo, "run", "-s", "beta@half.bogus=1", check=2).stderr


def test_noop_run_imports_no_stage_code(repo: Path) -> None:
    pipeline(repo, "run", "--to", "report")
    lock = json.loads((repo / "pipeline.lock").read_text())
    # same bytes, new mtime: the code is re-read (and hashed equal), not re-imported
    arith = repo / "fxlib/arith.py"
    arith.write_text(arith.read_text())
    probe = subprocess.run(
        [sys.executable, "-c", "import sys; from shared.pipeline import cli; sys.argv=['pipeline','-C',"
         f"{str(repo)!r},'run','--to','report'];\ntry:\n    cli.main()\nexcept SystemExit:\n    pass\n"
         "print('MODS', sorted(m for m in sys.modules if m.startswith(('fx', 'torch', 'numpy'))))"],
        capture_output=True, text=True, cwd=repo)
    assert "ran 0 stage(s)" in probe.stderr, probe.stderr
    assert "MODS []" in probe.stdout, probe.stdout + probe.stderr
    assert json.loads((repo / "pipeline.lock").read_text()) == lock


def _wait(cond, proc: subprocess.Popen, what: str) -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if cond():
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError(what)


def test_status_during_a_run_names_pid_since_and_progress(repo: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "shared.pipeline.cli", "-C", str(repo), "run",
                             "-s", "alpha.sleep_s=60", "-s", "alpha.n=5"], cwd=repo,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        _wait(lambda: any(p.read_text() == "partial\n" for p in (repo / "artifacts/.tmp").glob("alpha-*/numbers.txt")),
              proc, "the blocking stage never started")
        time.sleep(1.2)  # the activity file is rewritten at most once a second
        st = json.loads(pipeline(repo, "status", "--json").stdout)
        alpha = st["stages"]["alpha"]
        assert alpha["state"] == "running" and alpha["last_state"] == "missing"
        assert alpha["running"]["pid"] == proc.pid
        assert alpha["running"]["progress"] == {"desc": "parts", "completed": 5, "total": 5}
        assert alpha["running"]["log"].endswith("log.txt") and st["run"]["stage"] == "alpha"
        assert st["stages"]["beta@zero"]["state"] == "missing"
        text = pipeline(repo, "status").stdout
        assert f"alpha: running (PID {proc.pid}, since " in text and "parts 5 of 5)" in text
        assert f"a `pipeline run` is in progress: PID {proc.pid}" in text
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    # a killed run's activity file names a dead PID: status no longer says running
    st = status(repo)
    assert st["alpha"]["state"] == "missing"
