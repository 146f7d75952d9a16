"""motions.mcap: every clip's G1 link poses and joint states on one Foxglove timeline."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from shared.foxglove_mcap import McapRecorder
from shared.g1 import JOINT_NAMES
from stages.motion_retarget.g1_sites import body_poses, link_names
from stages.motion_retarget.retarget import RetargetedClip

CLIP_GAP_S = 1.0
"""Pause between consecutive clips on the timeline (s)."""


def write_mcap(path: Path, clips: list[RetargetedClip]) -> dict[str, tuple[int, int]]:
    """Write the clips one after another; returns clip -> (start, end) log time in ns."""
    links = link_names()
    spans: dict[str, tuple[int, int]] = {}
    t0 = 0
    with McapRecorder(path, profile="") as rec:
        for c in clips:
            pos, rot = body_poses(c.q, links)                               # [T, L, 3], [T, L, 3, 3]
            quat = Rotation.from_matrix(rot.reshape(-1, 3, 3)).as_quat().reshape(len(c.q), len(links), 4)
            times = t0 + np.round(np.arange(c.num_frames) / c.fps * 1e9).astype(np.int64)
            for t in range(c.num_frames):
                rec.link_poses(int(times[t]), links, pos[t], quat[t])
                rec.joint_states(int(times[t]), JOINT_NAMES, c.q[t, 7:], c.vel.joint_vel[t])
            spans[c.name] = (int(times[0]), int(times[-1]))
            rec.metadata(f"clip:{c.name}", {"kind": c.kind, "source": c.source, "start_ns": str(times[0]),
                                            "end_ns": str(times[-1]), "kept": json.dumps(c.kept),
                                            "fps": str(c.fps)})
            t0 = int(times[-1]) + int(CLIP_GAP_S * 1e9)
    return spans
