"""Standalone CLI: ``python -m stages.terrain_gen [--out DIR] [--set key=value ...]``."""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml

from shared.config import ConfigError, build, set_dotted
from shared.pipeline.context import StageContext

from .config import TerrainGenConfig
from .stage import run


def main(argv: list[str] | None = None) -> int:
    """Parse params, bake, write to ``--out``."""
    ap = argparse.ArgumentParser(prog="python -m stages.terrain_gen", description=__doc__)
    ap.add_argument("--out", default="artifacts/terrain_gen", help="output folder (default: artifacts/terrain_gen)")
    ap.add_argument("--params", type=Path, help="YAML file of params (a mapping)")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="override one param, dotted keys, YAML values (e.g. stairs.riser=[0.05,0.2])")
    args = ap.parse_args(argv)
    data: dict = {}
    if args.params is not None:
        data = yaml.safe_load(args.params.read_text()) or {}
        if not isinstance(data, dict):
            ap.error(f"{args.params}: expected a mapping of params")
    for item in args.sets:
        key, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--set {item!r}: expected KEY=VALUE")
        set_dotted(data, key, yaml.safe_load(value))
    try:
        cfg = build(TerrainGenConfig, data, "terrain_gen")
    except ConfigError as exc:
        ap.exit(2, f"error: {exc}\n")
    run(cfg, StageContext.standalone("terrain_gen", args.out))
    print(f"wrote {Path(args.out).resolve()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
