"""What a stage's entry point receives besides its config."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class StageContext:
    """Where a running stage reads its inputs and writes its outputs.

    A stage's entry point is ``run(cfg: <ConfigDataclass>, ctx: StageContext) -> None``.
    It writes only under ``out_dir``; the engine moves that folder to
    ``artifacts/<name>/`` atomically once ``run`` returns.
    """

    name: str
    """Stage name, as in pipeline.yaml."""
    out_dir: Path
    """Temporary folder that becomes artifacts/<name>/ on success."""
    repo_root: Path
    """The repository root (where pipeline.yaml lives)."""
    deps: dict[str, Path] = field(default_factory=dict)
    """Declared deps, repo-relative path as written in pipeline.yaml -> absolute path."""
    profile: str = "cpu"
    """The profile whose params were resolved."""
    optional: dict[str, Path] = field(default_factory=dict)
    """The ``optional_deps`` present when the run started (what the lock hashed), repo-relative -> absolute."""
    absent: dict[str, str | None] = field(default_factory=dict)
    """The ``optional_deps`` that were absent (recorded so in the lock) -> the stage that builds each (None: no
    stage does); names only, for messages: nothing of them is to be read."""

    def dep(self, rel: str) -> Path:
        """Absolute path of a declared dep or a present optional dep; a stage may read nothing else from artifacts/."""
        if rel in self.deps:
            return self.deps[rel]
        if rel in self.optional:
            return self.optional[rel]
        if rel in self.absent:
            raise KeyError(f"stage {self.name!r} reads {rel!r}, an optional dep that is absent in this run "
                           "(check ctx.optional_dep(rel) for None first)")
        raise KeyError(
            f"stage {self.name!r} reads {rel!r}, which is not among its deps or optional_deps in pipeline.yaml "
            f"(declared: {sorted([*self.deps, *self.optional, *self.absent])})"
        )

    def optional_dep(self, rel: str) -> Path | None:
        """Like ``dep``, but None for a declared optional dep that is absent in this run."""
        return None if rel in self.absent else self.dep(rel)

    def out(self, rel: str) -> Path:
        """Path inside the temporary output folder; parents are created."""
        p = self.out_dir / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    @classmethod
    def standalone(cls, name: str, out_dir: str | Path, deps: dict[str, Path] | None = None,
                   optional: dict[str, Path] | None = None) -> StageContext:
        """A context for running a stage outside the engine (tests, ``python -m stages.x``); ``optional``
        are optional deps, sorted into present and absent as the engine does."""
        out = Path(out_dir).resolve()
        out.mkdir(parents=True, exist_ok=True)
        opt = dict(optional or {})
        return cls(name=name, out_dir=out, repo_root=Path.cwd(), deps=dict(deps or {}),
                   optional={k: p for k, p in opt.items() if p.exists()},
                   absent={k: None for k, p in opt.items() if not p.exists()})
