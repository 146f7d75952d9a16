"""Standalone CLI: ``python -m stages.deploy --policy PATH --out DIR [--train-cfg PATH] [--terrain NPZ --tiles PARQUET]
[--set key=value ...]``. Without --terrain the gate runs on flat ground only."""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import yaml

from shared.config import ConfigError, build, set_dotted
from shared.pipeline.context import StageContext

from .bundle_writer import PolicyError
from .config import DeployConfig
from .runtime.manifest import BundleError
from .stage import GateFailed, run


def main(argv: list[str] | None = None) -> int:
    """Bundle and gate a policy into ``--out`` (written in a temp folder, moved in on success)."""
    ap = argparse.ArgumentParser(prog="python -m stages.deploy", description=__doc__)
    ap.add_argument("--policy", type=Path, required=True, help="an exported policy.onnx (train or distill_eval)")
    ap.add_argument("--train-cfg", type=Path, default=None,
                    help="its train_cfg.json (default: the one beside the policy, else the env defaults)")
    ap.add_argument("--terrain", type=Path, default=None, help="terrain_gen's terrain.npz: gate on one tile per type too")
    ap.add_argument("--tiles", type=Path, default=None, help="the tiles the policy was trained on (with --terrain)")
    ap.add_argument("--out", type=Path, required=True, help="bundle folder to create (must not exist)")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="override one param, dotted keys, YAML values (e.g. gate.policy_s=5)")
    args = ap.parse_args(argv)
    if args.out.exists():
        ap.error(f"--out {args.out}: already exists")
    if not args.policy.is_file():
        ap.error(f"--policy {args.policy}: no such file")
    if (args.terrain is None) != (args.tiles is None):
        ap.error("--terrain and --tiles go together")
    for given in (args.terrain, args.tiles, args.train_cfg):
        if given is not None and not given.is_file():
            ap.error(f"{given}: no such file")
    train_cfg = args.train_cfg or (args.policy.parent / "train_cfg.json")
    data: dict = {"policy": "policy.onnx", "train_cfg": "train_cfg.json" if train_cfg.is_file() else None,
                  "terrain": "terrain.npz" if args.terrain else None, "tiles": "tiles.parquet" if args.tiles else None}
    for item in args.sets:
        key, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--set {item!r}: expected KEY=VALUE")
        set_dotted(data, key, yaml.safe_load(value))
    try:
        cfg = build(DeployConfig, data, "deploy")
    except ConfigError as exc:
        ap.exit(2, f"error: {exc}\n")
    deps = {"policy.onnx": args.policy.resolve()} | ({"train_cfg.json": train_cfg.resolve()}
                                                     if cfg.train_cfg else {})
    if args.terrain is not None:
        deps |= {"terrain.npz": args.terrain.resolve(), "tiles.parquet": args.tiles.resolve()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{args.out.name}.", dir=args.out.parent))
    try:
        run(cfg, StageContext("deploy", tmp, Path.cwd(), deps))
    except (GateFailed, PolicyError, BundleError, ConfigError, KeyError, ValueError) as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    tmp.replace(args.out)
    print(f"wrote {args.out.resolve()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
