"""Each stage's state against the lock: ``up-to-date``, ``stale`` or ``missing``, with reasons.

A stage is stale when its resolved params, its code, a dep's content, an
output's content or a key package version differs from what the lock recorded,
or when an upstream stage is itself stale or missing. It is missing when it
never ran or one of its outputs is gone.

An optional dep counts by its content alone: the stage is stale when it appeared,
disappeared or changed since the lock recorded it (an unrecorded one counts as
absent). Its producer's state does not propagate: ``--to <stage>`` never builds
that producer, so a stale one would leave the stage stale for good.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from shared.config import deep_merge, flatten
from shared.pipeline import codehash, lock
from shared.pipeline.hashing import HashCache
from shared.pipeline.spec import PipelineSpec, params_dict

UP_TO_DATE, STALE, MISSING = "up-to-date", "stale", "missing"


@dataclass
class StageStatus:
    """One stage's state and why."""

    name: str
    """Stage name."""
    state: str
    """up-to-date, stale or missing."""
    reasons: list[str] = field(default_factory=list)
    """Human-readable causes, each naming what changed."""
    notes: list[str] = field(default_factory=list)
    """What does not make it stale but is worth knowing (an optional dep that is absent)."""

    def to_json(self) -> dict[str, Any]:
        """JSON form for ``pipeline status --json``."""
        return {"state": self.state, "reasons": self.reasons, "notes": self.notes}


ABSENT = {"absent": True}
"""Lock record of an optional dep that was not there when the stage ran."""


def optional_record(cache: HashCache, path: Path) -> dict[str, Any]:
    """Lock record of an optional dep: its hash and size, or ``ABSENT``."""
    e = cache.entry(path)
    return dict(ABSENT) if e is None else {"hash": e.hash, "size": e.size}


def raw_params(spec: PipelineSpec, name: str, profile: str, overrides: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The merged, unresolved param layers of a stage (what the user wrote)."""
    merged: dict[str, Any] = {}
    for layer, _, _ in spec.param_layers(name, profile, overrides):
        merged = deep_merge(merged, layer)
    return merged


class StatusChecker:
    """Computes stage states; resolves params (importing stage code) only when it must."""

    def __init__(self, spec: PipelineSpec, profile: str | None, overrides: dict[str, dict[str, Any]] | None,
                 cache: HashCache):
        self.spec = spec
        """The loaded pipeline."""
        self.profile = profile or spec.default_profile
        """Profile in force."""
        self.overrides = overrides or {}
        """``-s`` overrides, stage -> {key: value}."""
        self.cache = cache
        """File-hash cache."""
        self.lock = lock.read(spec.root)
        """The lock's stage records, read once."""
        self._resolved: dict[str, Any] = {}

    def resolved(self, name: str) -> dict[str, Any]:
        """Resolved params of a stage as a plain dict (imports that stage's config class only)."""
        if name not in self._resolved:
            cfg = self.spec.resolve_params(self.profile, self.overrides, names=[name])[name]
            self._resolved[name] = params_dict(cfg)
        return self._resolved[name]

    def check(self, name: str, upstream_states: dict[str, StageStatus]) -> StageStatus:
        """State of stage ``name`` given its upstream stages' states."""
        spec, root = self.spec, self.spec.root
        st = spec.stages[name]
        rec = self.lock.get(name)
        reasons: list[str] = []
        state = UP_TO_DATE

        for out in st.outs:
            if not (root / out).exists():
                reasons.append(f"output {out} is missing")
                state = MISSING
        if rec is None:
            if state == MISSING:
                return StageStatus(name, MISSING, ["never run (not in pipeline.lock)"])
            return StageStatus(name, STALE, ["outputs exist but the stage is not in pipeline.lock"])

        for up in st.upstream:
            us = upstream_states.get(up)
            if us is not None and us.state != UP_TO_DATE:
                reasons.append(f"upstream stage {up} is {us.state}")

        # code: cheap, and decides whether params can be compared without importing
        code = codehash.code_hashes(root, st.module)
        old_code = rec.get("code", {}).get("files", {})
        code_changed = code != old_code
        if code_changed:
            changed = sorted(k for k in set(code) | set(old_code) if code.get(k) != old_code.get(k))
            reasons.append("code changed: " + ", ".join(changed[:5]) + (" ..." if len(changed) > 5 else ""))

        raw = raw_params(spec, name, self.profile, self.overrides)
        if rec.get("profile") != self.profile:
            reasons.append(f"profile: {rec.get('profile')} -> {self.profile}")
        if code_changed or raw != rec.get("params_raw"):
            new, old = flatten(self.resolved(name)), flatten(rec.get("params", {}))
            for k in sorted(set(new) | set(old)):
                if new.get(k, "<unset>") != old.get(k, "<unset>"):
                    reasons.append(f"param {name}.{k}: {old.get(k, '<unset>')!r} -> {new.get(k, '<unset>')!r}")

        old_deps = rec.get("deps", {})
        for dep in st.deps:
            e = self.cache.entry(root / dep)
            prod = spec.producer_of(dep)
            via = f" (output of stage {prod})" if prod else ""
            if e is None:
                reasons.append(f"dep {dep}{via} is missing")
            elif old_deps.get(dep, {}).get("hash") != e.hash:
                reasons.append(f"dep {dep}{via} changed")

        old_opt = rec.get("optional_deps", {})
        notes: list[str] = []
        for dep in st.optional_deps:
            new = optional_record(self.cache, root / dep)
            # a lock from before the dep was optional has it among deps; none at all: it was absent
            old = old_opt.get(dep) or rec.get("deps", {}).get(dep) or ABSENT
            prod = spec.producer_of(dep)
            via = f" (output of stage {prod})" if prod else ""
            if new.get("absent"):
                notes.append(f"optional dep {dep} is absent" + (f"; `pipeline run --to {prod}` builds it" if prod else ""))
            if old.get("absent") and not new.get("absent"):
                reasons.append(f"optional dep {dep}{via} appeared")
            elif new.get("absent") and not old.get("absent"):
                reasons.append(f"optional dep {dep}{via} disappeared")
            elif old.get("hash") != new.get("hash"):
                reasons.append(f"optional dep {dep}{via} changed")

        old_outs = rec.get("outs", {})
        for out in st.outs:
            e = self.cache.entry(root / out)
            if e is not None and old_outs.get(out, {}).get("hash") != e.hash:
                reasons.append(f"output {out} was modified")

        pk, old_pk = lock.package_versions(), rec.get("packages", {})
        for p in sorted(pk):
            if pk[p] != old_pk.get(p):
                reasons.append(f"package {p}: {old_pk.get(p)} -> {pk[p]}")

        if state == UP_TO_DATE and reasons:
            state = STALE
        return StageStatus(name, state, reasons, notes)

    def all(self) -> dict[str, StageStatus]:
        """State of every stage, in topological order."""
        out: dict[str, StageStatus] = {}
        for name in self.spec.stages:
            out[name] = self.check(name, out)
        self.cache.save()
        codehash.save(self.spec.root)
        return out
