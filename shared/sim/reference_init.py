"""Reference-state initialisation: start episodes from random frames of motion_retarget's
motions.parquet (joint positions and velocities, root height, roll/pitch and base velocities),
placed at the env's spawn point with the spawn's heading."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

_COLUMNS = {
    "root_pos": ("root_pos", "root_position"),
    "root_quat": ("root_quat_wxyz", "root_quat", "root_quaternion", "root_rot"),
    "joint_pos": ("joint_pos", "joint_position", "dof_pos"),
    "joint_vel": ("joint_vel", "joint_velocity", "dof_vel"),
    "base_lin_vel": ("base_lin_vel", "root_lin_vel"),
    "base_ang_vel": ("base_ang_vel", "root_ang_vel"),
}
"""Field -> accepted column names (first found wins)."""


class ReferenceStates:
    """All frames of motions.parquet as tensors: root height, tilt, joint state, base-frame velocities."""

    def __init__(self, path: str | Path, device: torch.device | str = "cpu"):
        path = Path(path)
        table = pq.read_table(path)
        names = set(table.column_names)
        cols: dict[str, np.ndarray] = {}
        for field, options in _COLUMNS.items():
            name = next((c for c in options if c in names), None)
            if name is None:
                raise ValueError(f"{path}: no column for {field} (tried {list(options)}; have {sorted(names)})")
            cols[field] = np.asarray(table.column(name).to_pylist(), dtype=np.float64)
        meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
        # motion_retarget writes root_quat_wxyz; other files may say their order in the metadata
        order = "wxyz" if "root_quat_wxyz" in names else meta.get("quat_order", "wxyz")
        if order not in ("wxyz", "xyzw"):
            raise ValueError(f"{path}: schema metadata quat_order must be wxyz or xyzw, got {order!r}")
        quat = cols["root_quat"] if order == "wxyz" else cols["root_quat"][:, [3, 0, 1, 2]]
        shapes = {"root_pos": 3, "root_quat": 4, "joint_pos": 29, "joint_vel": 29, "base_lin_vel": 3, "base_ang_vel": 3}
        for k, w in shapes.items():
            if cols[k].ndim != 2 or cols[k].shape[1] != w:
                raise ValueError(f"{path}: column {k} must hold {w} values per row, got shape {cols[k].shape}")
        if len(quat) == 0:
            raise ValueError(f"{path}: no frames")
        f = lambda a: torch.as_tensor(a, dtype=torch.float32, device=device)  # noqa: E731
        self.height = f(cols["root_pos"][:, 2])
        """[F] root height above the ground (m)."""
        w, x, y, z = quat.T
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        # strip the heading: q_tilt = q_yaw^-1 * q, so the frame can be turned to any spawn heading
        hw, hz = np.cos(yaw / 2), -np.sin(yaw / 2)
        tilt = np.stack([hw * w - hz * z, hw * x - hz * y, hw * y + hz * x, hw * z + hz * w], axis=1)
        self.tilt = f(tilt / np.linalg.norm(tilt, axis=1, keepdims=True))
        """[F, 4] root orientation without its heading."""
        self.joint_pos = f(cols["joint_pos"])
        """[F, 29]."""
        self.joint_vel = f(cols["joint_vel"])
        """[F, 29]."""
        self.base_lin_vel = f(cols["base_lin_vel"])
        """[F, 3] base frame."""
        self.base_ang_vel = f(cols["base_ang_vel"])
        """[F, 3] base frame."""
        self.root_xy = f(cols["root_pos"][:, :2])
        """[F, 2] root position on the ground plane (m), in the clip's world frame."""
        self.yaw = f(np.unwrap(yaw))
        """[F] root heading (rad), unwrapped along the file."""
        names_in = set(table.column_names)
        clip = (np.asarray(table.column("clip_index").to_pylist(), dtype=np.int64) if "clip_index" in names_in
                else np.zeros(len(quat), dtype=np.int64))
        self.clip = torch.as_tensor(clip, device=device)
        """[F] clip index of each frame (0 for a file without a clip_index column)."""
        kinds = {int(c["clip_index"]): str(c.get("kind", c.get("clip", ""))) for c in json.loads(meta.get("clips", "[]"))}
        self.kind = [kinds.get(int(c), "") for c in clip]
        """[F] clip kind of each frame ("walk", "stand", ...; "" when the file does not say)."""
        self.fps = float(meta.get("fps", 50.0))
        """Frames per second of the file."""

    def __len__(self) -> int:
        return int(self.height.shape[0])

    def window_starts(self, length: int, kinds: tuple[str, ...] = ()) -> torch.Tensor:
        """[W] frames f such that f .. f + length - 1 lie in one clip whose kind is in ``kinds`` (all if empty)."""
        n = len(self)
        if length < 1 or length > n:
            raise ValueError(f"reference window: length must be in [1, {n}], got {length}")
        same = self.clip[length - 1:] == self.clip[: n - length + 1]
        ok = same & torch.as_tensor([not kinds or k in kinds for k in self.kind[: n - length + 1]],
                                    device=self.clip.device)
        starts = ok.nonzero(as_tuple=False).flatten()
        if len(starts) == 0:
            have = sorted(set(self.kind))
            raise ValueError(f"reference window: no {length}-frame window in clips of kinds {list(kinds)} (have {have})")
        return starts

    def sample(self, n: int, generator: torch.Generator) -> torch.Tensor:
        """[n] random frame indices."""
        return torch.randint(0, len(self), (n,), generator=generator, device=self.height.device)
