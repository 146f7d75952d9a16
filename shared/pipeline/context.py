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

    def dep(self, rel: str) -> Path:
        """Absolute path of a declared dep; a stage may read nothing else from artifacts/."""
        try:
            return self.deps[rel]
        except KeyError:
            raise KeyError(
                f"stage {self.name!r} reads {rel!r}, which is not among its deps in pipeline.yaml "
                f"(declared: {sorted(self.deps)})"
            ) from None

    def out(self, rel: str) -> Path:
        """Path inside the temporary output folder; parents are created."""
        p = self.out_dir / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    @classmethod
    def standalone(cls, name: str, out_dir: str | Path, deps: dict[str, Path] | None = None) -> StageContext:
        """A context for running a stage outside the engine (tests, ``python -m stages.x``)."""
        out = Path(out_dir).resolve()
        out.mkdir(parents=True, exist_ok=True)
        return cls(name=name, out_dir=out, repo_root=Path.cwd(), deps=dict(deps or {}))
