"""motions.parquet (one row per frame of every kept clip) and quality.parquet (one row per clip).

motions.parquet columns (rows ordered by clip_index, then frame; float32 unless noted):

====================  ==============================  =========================================
column                type                            meaning
====================  ==============================  =========================================
clip                  string                          clip id (unique)
clip_index            int32                           index of the clip in the clips metadata
frame                 int32                           frame within the clip, from 0
time                  float32                         seconds from the clip's start
root_pos              fixed_size_list<float32>[3]     pelvis origin, world (m)
root_quat_wxyz        fixed_size_list<float32>[4]     pelvis orientation, w x y z (MuJoCo order)
joint_pos             fixed_size_list<float32>[29]    rad, JOINT_NAMES order
joint_vel             fixed_size_list<float32>[29]    rad/s
base_lin_vel          fixed_size_list<float32>[3]     m/s, base frame
base_ang_vel          fixed_size_list<float32>[3]     rad/s, base frame
projected_gravity     fixed_size_list<float32>[3]     unit gravity in the base frame
amp_state             fixed_size_list<float32>[67]    s_t, shared.amp_state layout and scaling
contact_left          bool                            left foot in contact
contact_right         bool                            right foot in contact
====================  ==============================  =========================================

Schema metadata (UTF-8 JSON unless noted): ``joint_names``, ``fps``, ``amp_layout``
([[name, width], ...]), ``amp_layout_text``, ``joint_vel_scale``, ``default_joint_pos``,
``source_hashes`` ({source: "blake3:<hex>"}), ``clips`` (per clip: index, id, kind, source,
frames, start row, duration, kept, terrain, leg scale), ``conventions``.

A reference window of the AMP discriminator must stay inside one clip: take rows
``[start, start + frames)`` of a clip from the ``clips`` metadata (or filter on ``clip``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from shared.amp_state import AMP_DIM, JOINT_VEL_SCALE, LAYOUT, layout_metadata
from shared.g1 import DEFAULT_JOINT_POS, JOINT_NAMES
from stages.motion_retarget.keypoints import KEYPOINTS
from stages.motion_retarget.retarget import RetargetedClip

VECTOR_COLUMNS: dict[str, int] = {"root_pos": 3, "root_quat_wxyz": 4, "joint_pos": 29, "joint_vel": 29,
                                  "base_lin_vel": 3, "base_ang_vel": 3, "projected_gravity": 3,
                                  "amp_state": AMP_DIM}
"""Fixed-size list columns of motions.parquet and their widths."""


def motions_schema(metadata: dict[str, str] | None = None) -> pa.Schema:
    """The Arrow schema of motions.parquet."""
    fields = [pa.field("clip", pa.string()), pa.field("clip_index", pa.int32()), pa.field("frame", pa.int32()),
              pa.field("time", pa.float32())]
    fields += [pa.field(k, pa.list_(pa.float32(), n)) for k, n in VECTOR_COLUMNS.items()]
    fields += [pa.field("contact_left", pa.bool_()), pa.field("contact_right", pa.bool_())]
    return pa.schema(fields, metadata={k: v.encode() for k, v in (metadata or {}).items()})


def _fixed(a: np.ndarray) -> pa.FixedSizeListArray:
    a = np.ascontiguousarray(a, dtype=np.float32)
    return pa.FixedSizeListArray.from_arrays(pa.array(a.reshape(-1)), a.shape[1])


def write_motions(path: Path, clips: list[RetargetedClip], indices: list[int], clip_table: list[dict],
                  source_hashes: dict[str, str]) -> int:
    """Write the kept clips (with their indices in ``clip_table``); returns the row count."""
    cols: dict[str, list] = {k: [] for k in ("clip", "clip_index", "frame", "time", "contact_left",
                                             "contact_right", *VECTOR_COLUMNS)}
    for c, idx in zip(clips, indices, strict=True):
        T = c.num_frames
        cols["clip"] += [c.name] * T
        cols["clip_index"].append(np.full(T, idx, dtype=np.int32))
        cols["frame"].append(np.arange(T, dtype=np.int32))
        cols["time"].append((np.arange(T) / c.fps).astype(np.float32))
        cols["root_pos"].append(c.q[:, :3])
        cols["root_quat_wxyz"].append(np.concatenate([c.q[:, 6:7], c.q[:, 3:6]], axis=1))
        cols["joint_pos"].append(c.q[:, 7:])
        cols["joint_vel"].append(c.vel.joint_vel)
        cols["base_lin_vel"].append(c.vel.base_lin_vel)
        cols["base_ang_vel"].append(c.vel.base_ang_vel)
        cols["projected_gravity"].append(c.vel.projected_gravity)
        cols["amp_state"].append(c.amp)
        cols["contact_left"].append(c.contacts[:, 0])
        cols["contact_right"].append(c.contacts[:, 1])
    fps = clips[0].fps if clips else None
    meta = {
        "joint_names": json.dumps(list(JOINT_NAMES)),
        "fps": json.dumps(fps),
        "amp_layout": json.dumps([list(x) for x in LAYOUT]),
        "amp_layout_text": layout_metadata(),
        "joint_vel_scale": json.dumps(JOINT_VEL_SCALE),
        "default_joint_pos": json.dumps([float(x) for x in DEFAULT_JOINT_POS]),
        "source_hashes": json.dumps(source_hashes, sort_keys=True),
        "clips": json.dumps(clip_table),
        "conventions": json.dumps({
            "world": "z up, metres; terrain of each clip in clips[].terrain",
            "root_quat": "w x y z", "base_velocities": "base (pelvis) frame, finite differences",
            "amp_joint_pos": "relative to default_joint_pos", "amp_joint_vel": f"x{JOINT_VEL_SCALE}"}),
    }
    schema = motions_schema(meta)
    if clips:
        arrays = [pa.array(cols["clip"], pa.string()), pa.array(np.concatenate(cols["clip_index"])),
                  pa.array(np.concatenate(cols["frame"])), pa.array(np.concatenate(cols["time"]))]
        arrays += [_fixed(np.concatenate(cols[k])) for k in VECTOR_COLUMNS]
        arrays += [pa.array(np.concatenate(cols["contact_left"])), pa.array(np.concatenate(cols["contact_right"]))]
        table = pa.Table.from_arrays(arrays, schema=schema)
    else:
        table = schema.empty_table()
    pq.write_table(table, path, compression="zstd")
    return table.num_rows


def write_quality(path: Path, clips: list[RetargetedClip]) -> None:
    """One row per clip: residuals per keypoint, limits, skate, penetration, verdict."""
    rows: dict[str, list] = {k: [] for k in (
        "clip", "clip_index", "kind", "source", "frames", "duration_s", "kept", "verdict", "reason",
        "ik_residual_max_m", "ik_residual_mean_m", "ik_unconverged_frames", "ik_iterations_mean",
        "joint_limit_violations", "joint_limit_excess_max_rad", "joint_limit_excess_joint", "foot_skate_max_m", "foot_skate_speed_mps",
        "penetration_max_m", "ground_lift_max_m", "contact_frac_left", "contact_frac_right", "leg_scale")}
    for k in KEYPOINTS:
        rows[f"ik_residual_max_{k}_m"] = []
        rows[f"ik_residual_mean_{k}_m"] = []
    for i, c in enumerate(clips):
        q = c.quality
        finite_max = [v for v in q.residual_max.values() if np.isfinite(v)]
        finite_mean = [v for v in q.residual_mean.values() if np.isfinite(v)]
        vals = dict(clip=c.name, clip_index=i, kind=c.kind, source=c.source, frames=c.num_frames,
                    duration_s=c.duration, kept=q.kept, verdict="kept" if q.kept else "dropped",
                    reason="; ".join(q.reasons), ik_residual_max_m=max(finite_max, default=float("nan")),
                    ik_residual_mean_m=float(np.mean(finite_mean)) if finite_mean else float("nan"),
                    ik_unconverged_frames=q.unconverged_frames, ik_iterations_mean=q.iterations_mean,
                    joint_limit_violations=q.limit_violations, joint_limit_excess_max_rad=q.limit_excess_max,
                    joint_limit_excess_joint=q.limit_excess_joint,
                    foot_skate_max_m=q.foot_skate_max, foot_skate_speed_mps=q.foot_skate_speed,
                    penetration_max_m=q.penetration_max, ground_lift_max_m=q.ground_lift_max,
                    contact_frac_left=q.contact_frac[0], contact_frac_right=q.contact_frac[1],
                    leg_scale=c.scaling.root)
        for k in KEYPOINTS:
            vals[f"ik_residual_max_{k}_m"] = q.residual_max[k]
            vals[f"ik_residual_mean_{k}_m"] = q.residual_mean[k]
        for k, v in vals.items():
            rows[k].append(v)
    types = {"clip_index": pa.int32(), "frames": pa.int32(), "ik_unconverged_frames": pa.int32(),
             "joint_limit_violations": pa.int32(), "kept": pa.bool_(), "clip": pa.string(), "kind": pa.string(),
             "source": pa.string(), "verdict": pa.string(), "reason": pa.string(),
             "joint_limit_excess_joint": pa.string()}
    table = pa.table({k: pa.array(v, types.get(k, pa.float64())) for k, v in rows.items()})
    pq.write_table(table, path)
