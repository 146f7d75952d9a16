"""Runs one stage in its own process: ``python -m shared.pipeline.worker JOB.json``.

The engine starts this with stdout/stderr redirected to the stage log and a
progress pipe in ``PIPELINE_PROGRESS_FD``. A separate process keeps a crashing
or killed stage from taking the engine (and its lock bookkeeping) with it, and
dies with the engine (PR_SET_PDEATHSIG) so a ``kill -9`` leaves no orphan.
"""

from __future__ import annotations

import ctypes
import json
import signal
import sys
import traceback
from pathlib import Path


def _die_with_parent() -> None:
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:  # not Linux: the engine's own cleanup still applies
        pass


def main(job_path: str) -> int:
    _die_with_parent()
    job = json.loads(Path(job_path).read_text())
    root = Path(job["root"])
    sys.path.insert(0, str(root))

    from shared.config import build
    from shared.pipeline.context import StageContext
    from shared.pipeline.spec import _import_entry

    fn, cfg_cls = _import_entry(job["entry"], f"stages.{job['name']}.entry", root)
    cfg = build(cfg_cls, job["params"], job["name"])
    ctx = StageContext(name=job["name"], out_dir=Path(job["out_dir"]), repo_root=root,
                       deps={k: Path(v) for k, v in job["deps"].items()}, profile=job["profile"],
                       optional={k: Path(v) for k, v in job.get("optional", {}).items()},
                       absent=dict(job.get("absent", {})))
    print(f"[pipeline] stage {job['name']} (profile {job['profile']}) -> {ctx.out_dir}", flush=True)
    fn(cfg, ctx)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1]))
    except SystemExit:
        raise
    except BaseException:
        traceback.print_exc()
        sys.stderr.flush()
        sys.exit(1)
