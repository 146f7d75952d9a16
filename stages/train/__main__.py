"""``python -m stages.train``: the train stage outside the pipeline engine, e.g. under torchrun.

Params resolve exactly as ``pipeline run`` would (pipeline.yaml, ``--profile``, ``-s``); inputs are
the upstream artifacts already in artifacts/. Every rank trains; rank 0 writes ``--out``.

    torchrun --standalone --nproc_per_node=4 -m stages.train --profile paper --out artifacts/train_multi_gpu
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from shared.pipeline import spec as spec_mod
from shared.pipeline.context import StageContext
from stages.train.stage import run


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--profile", "-p", default=None, help="pipeline.yaml profile (default: its default_profile).")
@click.option("-s", "--set", "sets", multiple=True, metavar="KEY=VALUE", help="Override a train param.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output folder (rank 0 writes it).")
@click.option("--instance", default="parkourformer", show_default=True,
              help="Instance of the train matrix in pipeline.yaml (mlp, no_mse, ...).")
def main(profile: str | None, sets: tuple[str, ...], out: str, instance: str) -> None:
    """Train with the params pipeline.yaml resolves for one train instance."""
    name = f"train@{instance}"
    try:
        spec = spec_mod.load()
        spec.check_stage_name(name, "--instance")
        overrides = spec_mod.parse_overrides([f"{name}.{s}" for s in sets])
        cfg = spec.resolve_params(profile, overrides, names=[name])[name]
    except spec_mod.SpecError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    st = spec.stages[name]
    missing = [d for d in st.deps if not (spec.root / d).exists()]
    if missing:
        click.echo(f"error: missing inputs {missing}; run `pipeline run --to terrain_gen` and `--to motion_retarget` first", err=True)
        sys.exit(2)
    ctx = StageContext.standalone("train", Path(out), {d: spec.root / d for d in st.deps})
    ctx.repo_root = spec.root
    run(cfg, ctx)


if __name__ == "__main__":
    main()
