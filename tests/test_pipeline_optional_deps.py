"""Optional deps on the fixture pipeline tests/fixtures/pipeline/optional.yaml: viewer reads
artifacts/beta/two/sum.txt (an instance's out) and data/extra.txt only if present."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from pipeline_cli import copy_fixture, pipeline, ran

OPT = "artifacts/beta/two/sum.txt"
SEEN = "artifacts/viewer/seen.txt"


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    return copy_fixture(tmp_path, "optional.yaml")


def status(repo: Path) -> dict:
    return json.loads(pipeline(repo, "status", "--json").stdout)["stages"]


def lock(repo: Path) -> dict:
    return json.loads((repo / "pipeline.lock").read_text())["stages"]


def seen(repo: Path) -> str:
    return (repo / SEEN).read_text()


def edit_yaml(repo: Path, old: str, new: str) -> None:
    p = repo / "pipeline.yaml"
    text = p.read_text()
    assert old in text, old
    p.write_text(text.replace(old, new, 1))


def test_to_consumer_does_not_build_the_optional_producer(repo: Path) -> None:
    proc = pipeline(repo, "run", "--to", "viewer", "--dry-run")
    assert "beta@two" not in proc.stdout + proc.stderr
    assert ran(pipeline(repo, "run", "--to", "viewer")) == ["alpha", "viewer"]
    assert not (repo / "artifacts/beta").exists()
    assert seen(repo) == f"seen\ndeps: artifacts/alpha/numbers.txt\nabsent {OPT} (stage beta@two)\nabsent data/extra.txt\n"
    rec = lock(repo)["viewer"]
    assert rec["optional_deps"] == {OPT: {"absent": True}, "data/extra.txt": {"absent": True}}
    assert OPT not in rec["deps"]
    st = status(repo)["viewer"]
    assert st["state"] == "up-to-date"  # an absent optional dep is a note, not a reason
    assert f"optional dep {OPT} is absent; `pipeline run --to beta@two` builds it" in st["notes"]
    assert ran(pipeline(repo, "run", "--to", "viewer")) == []
    text = pipeline(repo, "status").stdout
    assert f"(optional dep {OPT} is absent; `pipeline run --to beta@two` builds it)" in text


def test_producer_built_later_makes_consumer_stale_and_it_sees_the_path(repo: Path) -> None:
    pipeline(repo, "run", "--to", "viewer")
    assert ran(pipeline(repo, "run", "--to", "beta@two")) == ["beta@two"]
    st = status(repo)["viewer"]
    assert st["state"] == "stale"
    assert st["reasons"] == [f"optional dep {OPT} (output of stage beta@two) appeared"]
    assert ran(pipeline(repo, "run", "--to", "viewer")) == ["viewer"]
    assert f"optional {OPT}: 8.0\n" in seen(repo) and f"absent {OPT}" not in seen(repo)
    locked = lock(repo)
    assert locked["viewer"]["optional_deps"][OPT]["hash"] == locked["beta@two"]["outs"][OPT]["hash"]
    assert locked["viewer"]["optional_deps"][OPT]["size"] == 4
    assert ran(pipeline(repo, "run", "--to", "viewer")) == []
    assert status(repo)["viewer"]["state"] == "up-to-date"


def test_changed_then_deleted_optional_dep_makes_consumer_stale(repo: Path) -> None:
    pipeline(repo, "run", "--to", "viewer")
    pipeline(repo, "run", "--to", "beta@two")
    pipeline(repo, "run", "--to", "viewer")
    edit_yaml(repo, "two: {offset: 2.0}", "two: {offset: 3.0}")
    # a named stage's downstream includes the stages reading it optionally
    assert ran(pipeline(repo, "run", "beta@two")) == ["beta@two", "viewer"]
    assert f"optional {OPT}: 9.0\n" in seen(repo)

    (repo / OPT).write_text("10.0\n")  # changed by hand: beta@two's output modified, viewer's input changed
    assert f"optional dep {OPT} (output of stage beta@two) changed" in status(repo)["viewer"]["reasons"]
    assert ran(pipeline(repo, "run", "--to", "viewer")) == ["viewer"]
    assert f"optional {OPT}: 10.0\n" in seen(repo)

    shutil.rmtree(repo / "artifacts/beta/two")
    st = status(repo)["viewer"]
    assert st["state"] == "stale" and st["reasons"] == [f"optional dep {OPT} (output of stage beta@two) disappeared"]
    assert ran(pipeline(repo, "run", "--to", "viewer")) == ["viewer"]  # and beta@two is not rebuilt for it
    assert not (repo / "artifacts/beta/two").exists()
    assert f"absent {OPT} (stage beta@two)" in seen(repo)
    assert lock(repo)["viewer"]["optional_deps"][OPT] == {"absent": True}

    (repo / "data/extra.txt").write_text("extra\n")  # an optional file no stage produces
    assert status(repo)["viewer"]["reasons"] == ["optional dep data/extra.txt appeared"]
    assert ran(pipeline(repo, "run", "--to", "viewer")) == ["viewer"]
    assert "optional data/extra.txt: extra\n" in seen(repo)


def test_full_run_orders_producer_before_consumer(repo: Path) -> None:
    # viewer is declared before beta: without the ordering edge it would run second, before beta@two
    assert ran(pipeline(repo, "run")) == ["alpha", "beta@zero", "beta@two", "viewer"]
    assert f"optional {OPT}: 8.0\n" in seen(repo)
    assert ran(pipeline(repo, "run")) == []
    assert {s["state"] for s in status(repo).values()} == {"up-to-date"}
    assert "viewer  <- alpha  (optional: beta@two)" in pipeline(repo, "dag").stdout
    assert "beta__two -. optional .-> viewer" in pipeline(repo, "dag", "--mermaid").stdout


def test_lock_from_before_a_dep_was_optional_is_not_stale(repo: Path) -> None:
    # moving a present dep to optional_deps keeps the stage up to date (its old hash sits under deps)
    edit_yaml(repo, "    optional_deps:\n      - artifacts/beta/two/sum.txt\n",
              "      - artifacts/beta/two/sum.txt\n    optional_deps:\n")
    assert ran(pipeline(repo, "run", "--to", "viewer")) == ["alpha", "beta@two", "viewer"]
    edit_yaml(repo, "      - artifacts/beta/two/sum.txt\n    optional_deps:\n",
              "    optional_deps:\n      - artifacts/beta/two/sum.txt\n")
    assert status(repo)["viewer"]["state"] == "up-to-date"


BAD = [
    ("    optional_deps:\n      - artifacts/beta/two/sum.txt\n",
     "    optional_deps:\n      - artifacts/alpha/numbers.txt\n",
     "pipeline.yaml:17: stages.viewer.optional_deps[0]: 'artifacts/alpha/numbers.txt' is also a dep "
     "('artifacts/alpha/numbers.txt'); list it in deps or optional_deps, not both"),
    ("    optional_deps:\n      - artifacts/beta/two/sum.txt\n",
     "    optional_deps:\n      - artifacts/alpha\n",
     "stages.viewer.optional_deps[0]: 'artifacts/alpha' is also a dep ('artifacts/alpha/numbers.txt')"),
    ("      - artifacts/beta/two/sum.txt\n", "      - ../outside.txt\n",
     "pipeline.yaml:17: stages.viewer.optional_deps[0]: path '../outside.txt' must be relative to the repo"),
    ("      - data/extra.txt\n", "      - /etc/passwd\n",
     "pipeline.yaml:18: stages.viewer.optional_deps[1]: path '/etc/passwd' must be relative to the repo"),
    ("      - artifacts/beta/two/sum.txt\n", "      - artifacts/beta/three/sum.txt\n",
     "pipeline.yaml:17: stages.viewer.optional_deps[0]: unknown optional dep 'artifacts/beta/three/sum.txt': "
     "no stage declares it as an out"),
    ("      - artifacts/beta/two/sum.txt\n", "      - artifacts/viewer/seen.txt\n",
     "stages.viewer.optional_deps[0]: 'artifacts/viewer/seen.txt' is the stage's own out"),
    ("      - artifacts/beta/two/sum.txt\n", "      - artifacts/gamma/*/sum.txt\n",
     "stages.viewer.optional_deps[0]: 'artifacts/gamma/*/sum.txt': 'gamma' is not a matrix stage"),
    ("    optional_deps:\n      - artifacts/beta/two/sum.txt\n      - data/extra.txt\n",
     "    optional_deps: artifacts/beta/two/sum.txt\n",
     "stages.viewer.optional_deps: expected a list of paths"),
    ("    optional_deps:\n", "    optional_dep:\n",
     "pipeline.yaml:16: stages.viewer.optional_dep: unknown key (known: entry, params, matrix, deps, optional_deps, outs)"),
]


@pytest.mark.parametrize("old,new,message", BAD, ids=[m[:60] for *_, m in BAD])
def test_bad_optional_deps_exit_2_naming_the_line(repo: Path, old: str, new: str, message: str) -> None:
    edit_yaml(repo, old, new)
    proc = pipeline(repo, "run", check=2)
    assert message in proc.stderr, proc.stderr
    assert not (repo / "artifacts").exists()


def test_wildcard_optional_dep_expands_to_every_instance(repo: Path) -> None:
    edit_yaml(repo, "      - artifacts/beta/two/sum.txt\n", "      - artifacts/beta/*/sum.txt\n")
    assert ran(pipeline(repo, "run", "--to", "viewer")) == ["alpha", "viewer"]
    assert set(lock(repo)["viewer"]["optional_deps"]) == {"artifacts/beta/zero/sum.txt", OPT, "data/extra.txt"}
    assert ran(pipeline(repo, "run", "--to", "beta@zero")) == ["beta@zero"]
    assert ran(pipeline(repo, "run", "--to", "viewer")) == ["viewer"]
    assert "optional artifacts/beta/zero/sum.txt: 6.0\n" in seen(repo) and f"absent {OPT}" in seen(repo)
