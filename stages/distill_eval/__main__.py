"""``python -m stages.distill_eval --policy PATH --out DIR``: evaluate policies outside the pipeline.

    python -m stages.distill_eval --policy artifacts/train/parkourformer/policy.onnx --out /tmp/eval \\
        --episodes 4 --types gaps_crossing up_stairs --rows 0 1 --noise clean train gaussian:0.05

Terrain: artifacts/terrain_gen/ (or ``--terrain DIR``). Outputs are written to a temporary folder
next to ``--out`` and moved into place only when everything succeeded.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import click

from shared.config import ConfigError, build
from shared.pipeline.context import StageContext
from stages.distill_eval.config import DistillEvalConfig
from stages.distill_eval.stage import TERRAIN, TILES, run


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--policy", "policies", multiple=True, required=True, type=click.Path(),
              help="A .pt checkpoint, a checkpoint folder or an .onnx export (repeat to compare).")
@click.option("--name", "names", multiple=True, help="Table row name of each --policy, in order.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output folder.")
@click.option("--episodes", type=int, default=None, help="Episodes per (type, row) cell.")
@click.option("--types", multiple=True, help="Terrain types (default: all).")
@click.option("--rows", multiple=True, type=int, help="Difficulty rows (default: all).")
@click.option("--noise", multiple=True, help="Noise settings: clean, train, <corruption>:<strength>.")
@click.option("--episode-s", type=float, default=None, help="Episode timeout (s).")
@click.option("--terrain", type=click.Path(file_okay=False), default="artifacts/terrain_gen",
              help="Folder with terrain.npz and tiles.parquet.")
@click.option("--no-video", is_flag=True, help="Skip the mp4.")
def main(policies, names, out, episodes, types, rows, noise, episode_s, terrain, no_video) -> None:
    """Per-terrain success, Table 1-3 figures and depth-noise sweeps of one or more policies."""
    if names and len(names) != len(policies):
        raise click.UsageError(f"--name given {len(names)} times for {len(policies)} --policy")
    params: dict = {"policies": [{"path": str(Path(p).resolve()), "name": names[i] if names else ""}
                                 for i, p in enumerate(policies)], "protocol": {}, "video": not no_video}
    for key, value in (("episodes", episodes), ("episode_length_s", episode_s)):
        if value is not None:
            params["protocol"][key] = value
    if types:
        params["protocol"]["types"] = list(types)
    if rows:
        params["protocol"]["rows"] = list(rows)
    if noise:
        params["noise"] = list(noise)
        params["table_noise"] = "train" if "train" in noise else noise[0]
    try:
        cfg = build(DistillEvalConfig, params, "distill_eval")
    except ConfigError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    tdir = Path(terrain)
    deps = {TERRAIN: tdir / "terrain.npz", TILES: tdir / "tiles.parquet"}
    missing = [str(p) for p in deps.values() if not p.is_file()]
    if missing:
        click.echo(f"error: missing terrain file(s) {missing}; run `pipeline run --to terrain_gen` first", err=True)
        sys.exit(2)
    final = Path(out).resolve()
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", dir=final.parent))
    try:
        ctx = StageContext.standalone("distill_eval", tmp, {k: v.resolve() for k, v in deps.items()})
        ctx.repo_root = Path("/")  # policy paths are absolute here
        run(cfg, ctx)
    except (ValueError, FileNotFoundError) as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if final.exists():
        shutil.rmtree(final)
    tmp.rename(final)
    click.echo(f"wrote {final}")


if __name__ == "__main__":
    main()
