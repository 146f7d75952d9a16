"""Stage entry point: sources -> retargeted clips -> motions.parquet, motions.mcap, quality.parquet,
joint_stats.parquet, plots/."""

from __future__ import annotations

import json
import time

from shared.pipeline.context import StageContext
from shared.progress import track
from stages.motion_retarget.config import RetargetConfig
from stages.motion_retarget.keypoints import KeypointClip
from stages.motion_retarget.retarget import RetargetedClip, retarget_clip
from stages.motion_retarget.sources import bvh_clips, find_bvh_files, procedural_clips

OUTPUTS = ("motions.parquet", "motions.mcap", "quality.parquet", "joint_stats.parquet", "plots")
"""What the stage writes under its output folder."""


def collect(cfg: RetargetConfig, ctx: StageContext) -> tuple[list[KeypointClip], dict[str, str]]:
    """All keypoint clips of the config and the hash of each source (BVH errors raise here)."""
    clips, hashes = [], {}
    if cfg.bvh:
        files = find_bvh_files(cfg.bvh, ctx.repo_root)
        c, h = bvh_clips(files, cfg.skeleton, cfg.units, cfg.up)
        clips += c
        hashes |= h
    if cfg.use_procedural:
        c, h = procedural_clips(cfg.procedural)
        clips += c
        hashes |= h
    names = [c.name for c in clips]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"clip ids collide between sources: {', '.join(dup)} (rename the BVH files)")
    return clips, hashes


def run(cfg: RetargetConfig, ctx: StageContext) -> None:
    """Retarget every source clip to the G1 and write the stage outputs into ``ctx.out_dir``."""
    from stages.motion_retarget.dataset import joint_stats, plot_joint_stats, still_joints, write_joint_stats
    from stages.motion_retarget.plots import plot_clip
    from stages.motion_retarget.recording import write_mcap
    from stages.motion_retarget.tables import write_motions, write_quality

    t_start = time.perf_counter()
    sources, hashes = collect(cfg, ctx)
    print(f"motion_retarget: {len(sources)} clip(s) from {len(hashes)} source(s)", flush=True)
    done: list[RetargetedClip] = [retarget_clip(c, cfg) for c in track(sources, "retarget", len(sources))]

    kept = [c for c in done if c.kept]
    for c in done:
        status = "kept   " if c.kept else "DROPPED"
        print(f"  {status} {c.name:28s} {c.duration:6.2f} s  residual max "
              f"{max(v for v in c.quality.residual_max.values() if v == v):.3f} m  skate "
              f"{c.quality.foot_skate_max:.3f} m" + ("" if c.kept else f"  <- {'; '.join(c.quality.reasons)}"),
              flush=True)
    kept_s = sum(c.duration for c in kept)
    print(f"motion_retarget: kept {len(kept)}/{len(done)} clips, {kept_s:.1f} s of reference motion", flush=True)
    if kept_s < cfg.min_kept_s:
        raise RuntimeError(f"motion_retarget: only {kept_s:.1f} s of motion kept, min_kept_s is {cfg.min_kept_s} "
                           f"(see the dropped clips above)")
    if cfg.require_all_kinds and cfg.use_procedural:
        missing = [k for k in cfg.procedural.kinds if not any(c.kind == k for c in kept)]
        if missing:
            raise RuntimeError(f"motion_retarget: no kept clip of kind(s) {', '.join(missing)} "
                               f"(require_all_kinds is set)")

    clip_table, start = [], 0
    for i, c in enumerate(done):
        clip_table.append({"clip_index": i, "clip": c.name, "kind": c.kind, "source": c.source,
                           "frames": c.num_frames, "start_row": start if c.kept else None,
                           "duration_s": c.duration, "kept": c.kept, "terrain": c.ground.describe(),
                           "leg_scale": c.scaling.root})
        start += c.num_frames if c.kept else 0
    rows = write_motions(ctx.out("motions.parquet"), kept, [done.index(c) for c in kept], clip_table, hashes)
    write_quality(ctx.out("quality.parquet"), done)
    stats = joint_stats(kept)
    write_joint_stats(ctx.out("joint_stats.parquet"), stats)
    still = still_joints(stats)
    print(f"motion_retarget: joints the kept reference holds still (std < 0.02 rad): "
          f"{', '.join(j.removesuffix('_joint') for j in still) or 'none'}", flush=True)
    if cfg.write_mcap:
        write_mcap(ctx.out("motions.mcap"), done)
    if cfg.write_plots:
        plots = ctx.out("plots")
        plots.mkdir(parents=True, exist_ok=True)
        for c in track(done, "plots", len(done)):
            plot_clip(plots / f"{c.name}.png", c)
        plot_joint_stats(plots / "joint_stats.png", stats)
    summary = {"clips": len(done), "kept": len(kept), "kept_s": kept_s, "rows": rows,
               "wall_s": time.perf_counter() - t_start}
    print("motion_retarget: " + json.dumps(summary), flush=True)
