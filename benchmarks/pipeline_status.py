"""Warm vs cold `pipeline status` over an artifacts tree of ~2 GB in 10k files.

Builds a throwaway repo whose one stage writes 10,000 files of 200 KiB into a
folder out, runs it through the engine (so the lock records every file), then
times the `pipeline status` command end to end (a fresh process, as a user
types it):
- cold: the hash cache deleted, so all 2 GB are rehashed;
- warm: the cache present, so each file costs one stat;
- noop run: `pipeline run` with everything up to date, which decides staleness exactly as status does
  and imports no stage code (target: <= 1.5x the warm status).
Writes artifacts/bench/pipeline_status.json.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
N_FILES = 10_000
FILE_BYTES = 200 * 1024

STAGE = '''
from dataclasses import dataclass
import numpy as np
from shared.pipeline.context import StageContext

@dataclass
class BulkConfig:
    n_files: int = 10
    file_bytes: int = 1024

def run(cfg: BulkConfig, ctx: StageContext) -> None:
    out = ctx.out("data/x").parent
    block = np.random.default_rng(0).integers(0, 256, cfg.file_bytes, dtype=np.uint8).tobytes()
    for i in range(cfg.n_files):
        sub = out / f"{i // 1000:02d}"
        sub.mkdir(exist_ok=True)
        (sub / f"f{i:05d}.bin").write_bytes(i.to_bytes(8, "little") + block[8:])
'''

PIPELINE = f'''
stages:
  bulk:
    entry: bulkstage.stage:run
    params: {{n_files: {N_FILES}, file_bytes: {FILE_BYTES}}}
    outs: [artifacts/bulk/data]
profiles:
  cpu: {{}}
'''


def status_time(repo: Path) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "shared.pipeline.cli", "-C", str(repo), "status", "--json"],
                          capture_output=True, text=True, check=True)
    dt = time.perf_counter() - t0
    state = json.loads(proc.stdout)["stages"]["bulk"]["state"]
    assert state == "up-to-date", proc.stdout
    return dt


def noop_run_time(repo: Path) -> float:
    """One `pipeline run` with nothing stale, end to end."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "shared.pipeline.cli", "-C", str(repo), "run"],
                          capture_output=True, text=True, check=True)
    dt = time.perf_counter() - t0
    assert "ran 0 stage(s)" in proc.stderr, proc.stderr
    return dt


def main() -> dict:
    tmp = Path(tempfile.mkdtemp(prefix="pipeline-status-bench-"))
    try:
        repo = tmp / "repo"
        (repo / "bulkstage").mkdir(parents=True)
        (repo / "bulkstage/__init__.py").write_text("")
        (repo / "bulkstage/stage.py").write_text(STAGE)
        (repo / "pipeline.yaml").write_text(PIPELINE)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "shared.pipeline.cli", "-C", str(repo), "run"], check=True,
                       capture_output=True)
        run_s = time.perf_counter() - t0
        total = sum(p.stat().st_size for p in (repo / "artifacts/bulk/data").rglob("*.bin"))
        cache = repo / ".pipeline/hashcache.json"
        cold = []
        for _ in range(2):
            cache.unlink()
            cold.append(status_time(repo))
        warm, noop = [], []
        for _ in range(5):  # interleaved, so both see the same machine load
            warm.append(status_time(repo))
            noop.append(noop_run_time(repo))
        # floor: a process that only starts Python and imports the CLI
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import shared.pipeline.cli"], check=True)
        startup = time.perf_counter() - t0
        result = {
            "n_files": N_FILES,
            "artifacts_gb": round(total / 1e9, 3),
            "first_run_s": round(run_s, 3),
            "cold_status_s": round(min(cold), 3),
            "warm_status_s": round(min(warm), 3),
            "warm_status_median_s": round(sorted(warm)[len(warm) // 2], 3),
            "noop_run_s": round(min(noop), 3),
            "noop_run_median_s": round(sorted(noop)[len(noop) // 2], 3),
            "cli_startup_s": round(startup, 3),
            "cold_hash_gb_per_s": round(total / 1e9 / min(cold), 3),
            "ratio_warm_vs_cold": round(min(warm) / min(cold), 4),
            "ratio_noop_run_vs_status": round(min(noop) / min(warm), 3),
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    out = ROOT / "artifacts/bench/pipeline_status.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))
    assert result["warm_status_s"] <= 1.0, "warm status exceeds the 1 s target"
    assert result["ratio_noop_run_vs_status"] <= 1.5, "a no-op run costs more than 1.5x the warm status"
    return result


if __name__ == "__main__":
    main()
