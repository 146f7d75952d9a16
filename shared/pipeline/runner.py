"""``pipeline run``: pick the stages to run, run each in a worker, publish outputs atomically.

Selection (``dvc repro`` semantics):
- no target: every stage that is stale or missing, in dependency order;
- ``--to X``: X and its upstream, those that are stale;
- ``X [Y ...]``: the named stages and their upstream, if stale, then their
  downstream, each if still stale once its inputs have been rebuilt;
- ``--force``: every selected stage runs, stale or not (with named stages:
  them and their downstream).

An optional dep's producer is never selected for it; when it is selected anyway,
it runs first (the topological order holds those edges too), and the consumer,
checked after it, is stale if the optional dep appeared or changed.

A stage writes into ``artifacts/.tmp/<stage>-<pid>-<n>/``. Only when it exits 0
with every declared out present is the old ``artifacts/<stage>/`` moved aside,
the new one renamed into place and the lock updated. A failure or a kill at any
point leaves the previous outputs or none, never a mix.
"""

from __future__ import annotations

import fcntl
import itertools
import json
import os
import select
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from shared.pipeline import codehash, lock
from shared.pipeline.activity import Activity, pid_alive
from shared.pipeline.hashing import LOG_NAME, HashCache
from shared.pipeline.spec import PipelineSpec, SpecError, params_dict
from shared.pipeline.status import (
    MISSING,
    UP_TO_DATE,
    StageStatus,
    StatusChecker,
    optional_record,
    raw_params,
)

STATE_DIR = ".pipeline"
"""Engine state beside pipeline.yaml: the run lock and the hash cache (git-ignored)."""


class RunError(Exception):
    """A run could not complete (stage failure, busy lock); the CLI exits 1."""

    exit_code = 1


def cache_for(root: Path) -> HashCache:
    """The repo's persistent hash cache."""
    return HashCache(root / STATE_DIR / "hashcache.json")


# --------------------------------------------------------------------------- run lock


class RunLock:
    """One ``pipeline run`` per repo: an flock on ``.pipeline/run.lock`` holding the owner's PID.

    The kernel drops an flock when its holder dies, so a lock left by a dead
    (even ``kill -9``-ed) run is simply taken over; the stale PID is reported.
    """

    def __init__(self, root: Path):
        self.path = root / STATE_DIR / "run.lock"
        """The lock file."""
        self.took_over_from: int | None = None
        """PID of a dead run whose lock was taken over, if any."""
        self._fd: int | None = None

    def __enter__(self) -> RunLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise RunError(f"another `pipeline run` is in progress: PID {holder} holds {self.path}") from None
        old = os.pread(fd, 64, 0).decode(errors="replace").strip()
        if old.isdigit() and int(old) != os.getpid() and not pid_alive(int(old)):
            self.took_over_from = int(old)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


# --------------------------------------------------------------------------- selection


def select_stages(spec: PipelineSpec, targets: list[str], to: str | None, force: bool) -> tuple[list[str], set[str]]:
    """(candidate stages in order, stages forced to run); a matrix name stands for all its instances."""
    if to and targets:
        raise SpecError("give either stage names or --to, not both")
    if to:
        cands = spec.upstream_closure(spec.expand([to], "--to"))
        return cands, set(cands) if force else set()
    if targets:
        names = spec.expand(targets, "pipeline run")
        down = spec.downstream(names)
        keep = set(spec.upstream_closure(names)) | set(down)
        return [n for n in spec.stages if n in keep], set(down) if force else set()
    cands = spec.upstream_closure(spec.default_targets) if spec.default_targets else list(spec.stages)
    return cands, set(cands) if force else set()


# --------------------------------------------------------------------------- execution


_counter = itertools.count()


def _tail(path: Path, n: int = 20) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return ""


def _publish(tmp: Path, final: Path, trash_root: Path) -> None:
    """Swap ``tmp`` into ``final``: at every instant ``final`` is the old folder, absent, or the new one."""
    trash_root.mkdir(parents=True, exist_ok=True)
    if final.exists():
        old = trash_root / f"{final.name}-{os.getpid()}-{next(_counter)}"
        os.rename(final, old)
        os.rename(tmp, final)
        shutil.rmtree(old, ignore_errors=True)
    else:
        final.parent.mkdir(parents=True, exist_ok=True)
        os.rename(tmp, final)


def execute_stage(spec: PipelineSpec, name: str, cfg: Any, profile: str, raw: dict[str, Any],
                  cache: HashCache, on_progress: Callable[[dict], None] | None = None,
                  activity: Activity | None = None) -> dict[str, Any]:
    """Run one stage in a worker process and publish its outputs; returns its lock record."""
    root, st = spec.root, spec.stages[name]
    artifacts = root / "artifacts"
    tmp_root = artifacts / ".tmp"
    tmp = tmp_root / f"{name}-{os.getpid()}-{next(_counter)}"
    tmp.mkdir(parents=True)
    log_path = tmp / LOG_NAME
    final = root / st.folder

    # Record what the stage is about to read, so the lock describes the run that happened.
    code = codehash.code_hashes(root, st.module)
    deps = {}
    for d in st.deps:
        e = cache.entry(root / d)
        if e is None:
            shutil.rmtree(tmp, ignore_errors=True)
            prod = spec.producer_of(d)
            raise RunError(f"stage {name}: dep {d} is missing" + (f" (run stage {prod} first)" if prod else ""))
        deps[d] = {"hash": e.hash, "size": e.size}
    # hashed now, like deps: the stage sees exactly the optional deps this record calls present
    optional = {d: optional_record(cache, root / d) for d in st.optional_deps}

    job = {"root": str(root), "name": name, "entry": st.entry, "params": params_dict(cfg), "profile": profile,
           "out_dir": str(tmp), "deps": {d: str(root / d) for d in st.deps},
           "optional": {d: str(root / d) for d, r in optional.items() if not r.get("absent")},
           "absent": {d: spec.producer_of(d) for d, r in optional.items() if r.get("absent")}}
    job_path = tmp_root / f"{tmp.name}.job.json"
    job_path.write_text(json.dumps(job))

    r, w = os.pipe()
    env = dict(os.environ, PIPELINE_PROGRESS_FD=str(w), PYTHONUNBUFFERED="1",
               PYTHONPATH=os.pathsep.join([str(root), *filter(None, [os.environ.get("PYTHONPATH")])]))
    start = time.monotonic()
    if activity is not None:
        activity.stage(name, log_path)
    with open(log_path, "wb") as logf:
        proc = subprocess.Popen([sys.executable, "-m", "shared.pipeline.worker", str(job_path)], cwd=root,
                                stdout=logf, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                pass_fds=(w,), env=env)
    os.close(w)
    buf = b""
    try:
        while True:
            ready, _, _ = select.select([r], [], [], 0.2)
            if ready:
                chunk = os.read(r, 65536)
                if not chunk:
                    break
                buf += chunk
                *lines, buf = buf.split(b"\n")
                if on_progress and lines:
                    try:
                        on_progress(json.loads(lines[-1]))
                    except ValueError:
                        pass
            elif proc.poll() is not None:
                break
            elif activity is not None:
                activity.flush()
        rc = proc.wait()
    except BaseException:  # Ctrl-C: stop the worker, leave the previous outputs untouched
        proc.kill()
        proc.wait()
        shutil.rmtree(tmp, ignore_errors=True)
        job_path.unlink(missing_ok=True)
        raise
    finally:
        os.close(r)
    duration = time.monotonic() - start
    job_path.unlink(missing_ok=True)

    missing = [o for o in st.outs if not (tmp / Path(o).relative_to(st.folder)).exists()]
    if rc != 0 or missing:
        final.mkdir(parents=True, exist_ok=True)
        shutil.move(str(log_path), final / LOG_NAME)
        shutil.rmtree(tmp, ignore_errors=True)
        why = f"exited with code {rc}" if rc != 0 else f"did not write its declared outs: {', '.join(missing)}"
        tail = _tail(final / LOG_NAME)
        raise RunError(f"stage {name} failed: {why}\nlog: {(final / LOG_NAME).relative_to(root)}\n"
                       + (f"--- last lines of the log ---\n{tail}" if tail else ""))

    _publish(tmp, final, artifacts / ".trash")
    outs = {}
    for o in st.outs:
        e = cache.entry(root / o)
        assert e is not None  # checked in tmp above, then renamed as a whole
        outs[o] = e.to_json()
    record = {
        "profile": profile,
        "params": params_dict(cfg),
        "params_raw": raw,
        "deps": deps,
        **({"optional_deps": optional} if optional else {}),  # path -> hash and size, or {"absent": true}
        "code": {"hash": codehash.combined(code), "files": code},
        "outs": outs,
        "duration_s": round(duration, 3),
        "finished_at": datetime.now(UTC).isoformat(timespec="seconds"),
        "packages": lock.package_versions(),
    }
    lock.write_stage(root, name, record)
    cache.save()
    codehash.save(root)
    return record


def clean_leftovers(root: Path) -> None:
    """Remove temp/trash folders of earlier runs (only ever called while holding the run lock)."""
    for d in ("artifacts/.tmp", "artifacts/.trash"):
        shutil.rmtree(root / d, ignore_errors=True)


def run(spec: PipelineSpec, targets: list[str], to: str | None, force: bool, profile: str | None,
        overrides: dict[str, dict[str, Any]], dry_run: bool = False,
        report: Callable[[str], None] = print,
        on_progress: Callable[[str, dict], None] | None = None,
        on_stage: Callable[[str, int, int], None] | None = None) -> list[str]:
    """Run the selected stages that need it; returns the names of the stages that ran.

    What is stale is decided first, from the lock and file hashes alone; only when something will
    run are the config classes imported and every param validated (a no-op run imports no stage).
    """
    profile = profile or spec.default_profile
    if profile not in spec.profiles:
        raise SpecError(f"--profile: unknown profile {profile!r} (profiles: {', '.join(spec.profiles)})")
    for name in overrides:
        spec.check_stage_name(name, "-s")
    if overrides:  # what the user typed is checked even when nothing turns out to be stale
        spec.resolve_params(profile, overrides, names=[n for n in spec.stages if spec.stages[n].base in overrides
                                                        or n in overrides])
    cands, forced = select_stages(spec, targets, to, force)
    root = spec.root
    cache = cache_for(root)
    ran: list[str] = []
    with RunLock(root) as rl:
        if rl.took_over_from is not None:
            report(f"taking over the run lock left by dead PID {rl.took_over_from}")
        clean_leftovers(root)
        checker = StatusChecker(spec, profile, overrides, cache)
        if not forced and not _anything_to_run(checker, cands):
            for name in cands:
                report(f"{name}: up-to-date")
            cache.save()
            codehash.save(root)
            return ran
        spec.validate()  # every profile's params, before any stage runs
        resolved = spec.resolve_params(profile, overrides, names=cands)
        activity = Activity(root / STATE_DIR)
        states: dict[str, StageStatus] = {}
        try:
            for i, name in enumerate(cands):
                blocked = [u for u in spec.stages[name].upstream if u not in cands and checker.check(u, {}).state == MISSING]
                if blocked:  # a named stage's downstream that also needs stages this run does not build
                    report(f"{name}: skipped (upstream {', '.join(blocked)} never built; run it with --to {name})")
                    states[name] = StageStatus(name, MISSING)
                    continue
                s = checker.check(name, states)
                if name not in forced and s.state == UP_TO_DATE:
                    states[name] = s
                    report(f"{name}: up-to-date")
                    continue
                why = "forced" if name in forced and s.state == UP_TO_DATE else "; ".join(s.reasons[:3])
                if dry_run:
                    report(f"{name}: would run ({why})")
                    states[name] = StageStatus(name, UP_TO_DATE)
                    continue
                report(f"{name}: running ({why})")
                if on_stage:
                    on_stage(name, i, len(cands))

                def progress(ev: dict, n: str = name) -> None:
                    activity.progress(ev)
                    if on_progress:
                        on_progress(n, ev)

                try:
                    rec = execute_stage(spec, name, resolved[name], profile,
                                        raw_params(spec, name, profile, overrides), cache, progress, activity)
                finally:
                    activity.stage_done()
                checker.lock[name] = rec
                states[name] = StageStatus(name, UP_TO_DATE)
                report(f"{name}: done in {rec['duration_s']:.1f} s")
                ran.append(name)
        finally:
            activity.close()
    return ran


def _anything_to_run(checker: StatusChecker, cands: list[str]) -> bool:
    """Whether any candidate is stale or missing (stops at the first one)."""
    states: dict[str, StageStatus] = {}
    for name in checker.spec.stages:
        if name not in cands:
            continue
        states[name] = checker.check(name, states)
        if states[name].state != UP_TO_DATE:
            return True
    return False


def verify(spec: PipelineSpec) -> list[str]:
    """Rehash every locked output (ignoring the cache); returns mismatch descriptions."""
    problems = []
    cache = HashCache(None)
    for name, rec in lock.read(spec.root).items():
        for out, old in rec.get("outs", {}).items():
            path = spec.root / out
            if not path.exists():
                problems.append(f"{out}: missing (stage {name})")
                continue
            e = cache.entry(path, use_cache=False)
            assert e is not None
            if e.hash == old.get("hash"):
                continue
            if old.get("files") is None or e.files is None:
                problems.append(f"{out}: content hash mismatch (stage {name})")
                continue
            for rel in sorted(set(old["files"]) | set(e.files)):
                a, b = old["files"].get(rel), e.files.get(rel)
                if a is None:
                    problems.append(f"{out}/{rel}: unexpected new file (stage {name})")
                elif b is None:
                    problems.append(f"{out}/{rel}: missing (stage {name})")
                elif a[0] != b[0]:
                    problems.append(f"{out}/{rel}: content hash mismatch (stage {name})")
    return problems
