"""Collect the stage's sources as keypoint clips: BVH files/folders and the procedural motions.

Every BVH is parsed and mapped before anything is retargeted, so a bad file stops the
stage before any output exists.
"""

from __future__ import annotations

from pathlib import Path

import blake3
import numpy as np

from stages.motion_retarget import procedural as proc
from stages.motion_retarget.bvh import parse_bvh
from stages.motion_retarget.config import ProceduralConfig
from stages.motion_retarget.keypoints import KeypointClip
from stages.motion_retarget.skeletons import keypoints_from_bvh, load_profile


def find_bvh_files(paths: tuple[str, ...] | list[str], root: Path) -> list[Path]:
    """BVH files named directly or found (recursively, sorted) under folders; relative paths from ``root``."""
    out: list[Path] = []
    for p in paths:
        path = Path(p)
        path = path if path.is_absolute() else root / path
        if path.is_dir():
            found = sorted(f for f in path.rglob("*") if f.suffix.lower() == ".bvh" and f.is_file())
            if not found:
                raise FileNotFoundError(f"{path}: folder contains no .bvh files")
            out += found
        elif path.is_file():
            out.append(path)
        else:
            raise FileNotFoundError(f"{path}: no such BVH file or folder")
    return out


def file_hash(path: Path) -> str:
    """``blake3:<hex>`` of a file's bytes."""
    return "blake3:" + blake3.blake3(path.read_bytes()).hexdigest()


def bvh_clips(files: list[Path], skeleton: str, units: str, up: str) -> tuple[list[KeypointClip], dict[str, str]]:
    """Parse and map every file (raising on the first bad one); clip ids are unique file stems."""
    profile = load_profile(skeleton)
    clips, hashes, seen = [], {}, set()
    for f in files:
        bvh = parse_bvh(f)
        name = f.stem
        k = 2
        while name in seen:
            name = f"{f.stem}_{k}"
            k += 1
        seen.add(name)
        clips.append(keypoints_from_bvh(bvh, profile, units=units, up=up, name=name))
        hashes[str(f)] = file_hash(f)
    return clips, hashes


def procedural_clips(cfg: ProceduralConfig) -> tuple[list[KeypointClip], dict[str, str]]:
    """The configured built-in motions, and a hash of each generated keypoint array."""
    fps, d = cfg.fps, cfg.duration_s
    clips: list[KeypointClip] = []
    for kind in cfg.kinds:
        if kind == "stand":
            clips.append(proc.stand_clip(d, fps))
        elif kind == "walk":
            clips += [proc.walk_clip(v, d, fps) for v in cfg.walk_speeds]
        elif kind == "walk_turn":
            clips += [proc.walk_clip(cfg.turn_speed, d, fps, turn_rate=r) for r in cfg.turn_rates]
        elif kind == "jog":
            clips += [proc.jog_clip(v, d, fps) for v in cfg.jog_speeds]
        elif kind in ("stairs_up", "stairs_down"):
            clips.append(proc.stairs_clip(kind == "stairs_up", cfg.stair_count, cfg.stair_rise, cfg.stair_tread, fps))
        elif kind == "box":
            clips.append(proc.box_clip(cfg.box_height, cfg.box_depth, fps))
        elif kind == "gap":
            clips.append(proc.gap_clip(cfg.gap_width, cfg.gap_depth, fps))
        else:  # config validation rejects unknown kinds; this guards new KINDS without a builder
            raise ValueError(f"procedural.kinds: no builder for {kind!r}")
    hashes = {c.source: "blake3:" + blake3.blake3(np.ascontiguousarray(c.positions).tobytes()).hexdigest()
              for c in clips}
    return clips, hashes
