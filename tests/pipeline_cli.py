"""Helpers of the pipeline engine tests: a copy of the fixture pipeline, the CLI, the stages a run ran."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

FIXTURE = Path(__file__).parent / "fixtures" / "pipeline"


def copy_fixture(tmp_path: Path, pipeline_yaml: str = "pipeline.yaml") -> Path:
    """A fresh copy of the fixture pipeline (no artifacts, lock or state) using ``pipeline_yaml``."""
    dst = tmp_path / "repo"
    shutil.copytree(FIXTURE, dst, ignore=shutil.ignore_patterns("__pycache__", "artifacts", ".pipeline", "pipeline.lock"))
    if pipeline_yaml != "pipeline.yaml":
        (dst / "pipeline.yaml").write_text((FIXTURE / pipeline_yaml).read_text())
    return dst


def pipeline(repo: Path, *args: str, check: int | None = 0) -> subprocess.CompletedProcess:
    """Run ``pipeline -C repo *args``; with ``check``, assert that exit code."""
    proc = subprocess.run([sys.executable, "-m", "shared.pipeline.cli", "-C", str(repo), *args],
                          capture_output=True, text=True, cwd=repo, timeout=120)
    if check is not None:
        assert proc.returncode == check, f"exit {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    return proc


def ran(proc: subprocess.CompletedProcess) -> list[str]:
    """The stages a run's summary line names."""
    for line in (proc.stdout + proc.stderr).splitlines():
        if line.startswith("ran "):
            return line.split(":", 1)[1].strip().split(", ") if ":" in line else []
    raise AssertionError(f"no summary line in\n{proc.stderr}")
