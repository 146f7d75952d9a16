"""``python -m stages.distill_eval.distill_main``: the distill stage outside the pipeline engine, e.g. under torchrun.

Params resolve exactly as ``pipeline run`` would (pipeline.yaml, ``--profile``, ``-s``); inputs are the
upstream artifacts already in artifacts/ (terrain_gen, train@teacher). Every rank distils (rsl-rl's
DistillationRunner sets up NCCL from WORLD_SIZE/RANK/LOCAL_RANK, the student's gradients are
all-reduced); rank 0 writes ``--out``.

    torchrun --standalone --nproc_per_node=4 -m stages.distill_eval.distill_main --profile paper --out artifacts/distill_multi_gpu
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from shared.pipeline import spec as spec_mod
from shared.pipeline.context import StageContext
from stages.distill_eval.distill import run


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--profile", "-p", default=None, help="pipeline.yaml profile (default: its default_profile).")
@click.option("-s", "--set", "sets", multiple=True, metavar="KEY=VALUE", help="Override a distill param.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output folder (rank 0 writes it).")
def main(profile: str | None, sets: tuple[str, ...], out: str) -> None:
    """Distil with the params pipeline.yaml resolves for the distill stage."""
    try:
        spec = spec_mod.load()
        overrides = spec_mod.parse_overrides([f"distill.{s}" for s in sets])
        cfg = spec.resolve_params(profile, overrides, names=["distill"])["distill"]
    except spec_mod.SpecError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    st = spec.stages["distill"]
    missing = [d for d in st.deps if not (spec.root / d).exists()]
    if missing:
        click.echo(f"error: missing inputs {missing}; run `pipeline run --to train@teacher` first", err=True)
        sys.exit(2)
    ctx = StageContext.standalone("distill", Path(out), {d: spec.root / d for d in st.deps})
    ctx.repo_root = spec.root
    run(cfg, ctx)


if __name__ == "__main__":
    main()
