"""Standalone retargeting: ``python -m stages.motion_retarget FILE_OR_FOLDER ... --out DIR``.

Writes motions.parquet, motions.mcap, quality.parquet, joint_stats.parquet and plots/ into DIR, as the
pipeline stage does, so a user can check their own BVH data before a full pipeline run.
Output appears only when everything succeeded: it is written to a temporary folder
beside DIR and moved in at the end.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

from shared.config import ConfigError, build
from shared.pipeline.context import StageContext


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the process exit code."""
    p = argparse.ArgumentParser(
        prog="python -m stages.motion_retarget",
        description="Retarget BVH motion (files or folders) to the Unitree G1 and write motions.parquet, "
                    "motions.mcap, quality.parquet, joint_stats.parquet and plots/ into --out.")
    p.add_argument("paths", nargs="*", help="BVH files or folders (searched recursively)")
    p.add_argument("--skeleton", default="lafan1", help="skeleton profile: lafan1, cmu or PATH.yaml (default lafan1)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--units", default="auto", help="length unit of the files: auto, m, cm, mm, inch, cmu_asf")
    p.add_argument("--up", default="auto", choices=("auto", "y", "z"), help="up axis of the files")
    p.add_argument("--fps", type=float, default=50.0, help="output rate in Hz (default 50, the policy rate)")
    p.add_argument("--procedural", action="store_true", help="also generate the built-in procedural motions")
    p.add_argument("--no-mcap", action="store_true", help="skip motions.mcap")
    p.add_argument("--no-plots", action="store_true", help="skip the per-clip PNGs")
    a = p.parse_args(argv)
    if not a.paths and not a.procedural:
        p.error("give BVH files or folders, or --procedural")

    from stages.motion_retarget.config import RetargetConfig
    from stages.motion_retarget.stage import OUTPUTS, run

    try:
        cfg = build(RetargetConfig, {"bvh": [str(Path(x).resolve()) for x in a.paths], "skeleton": a.skeleton,
                                     "units": a.units, "up": a.up, "fps": a.fps, "use_procedural": a.procedural,
                                     "write_mcap": not a.no_mcap, "write_plots": not a.no_plots})
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(a.out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        run(cfg, StageContext.standalone("motion_retarget", tmp))
        out.mkdir(parents=True, exist_ok=True)
        for name in OUTPUTS:
            src, dst = tmp / name, out / name
            if not src.exists():
                continue
            if dst.is_dir():
                shutil.rmtree(dst)
            elif dst.exists():
                dst.unlink()
            src.replace(dst)
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"wrote {', '.join(n for n in OUTPUTS if (out / n).exists())} to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
