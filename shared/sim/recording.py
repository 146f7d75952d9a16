"""MCAP recordings of selected envs' episodes, for Foxglove.

Per recorded env ``i`` and control step: ``/env{i}/joint_states`` (foxglove.JointStates),
``/env{i}/base`` (foxglove.FrameTransform world -> env{i}/pelvis), ``/env{i}/depth``
(foxglove.RawImage, 32FC1, processed depth in [0, 1]) and ``/env{i}/command``
(foxglove.Vector3: vx, vy, yaw rate). At each episode start ``/env{i}/tile`` (foxglove.SceneUpdate)
references the tile's mesh: terrain_gen's ``tiles/<tile>.glb`` by URL when a mesh folder is
given, else a GLB of the tile cut from the heightfield, embedded.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
import trimesh
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.ModelPrimitive_pb2 import ModelPrimitive
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap_protobuf.writer import Writer

from shared.g1 import JOINT_NAMES

if TYPE_CHECKING:
    from shared.sim.env import ParkourEnv


def _stamp(ns: int) -> Timestamp:
    t = Timestamp()
    t.FromNanoseconds(ns)
    return t


def tile_glb(env: ParkourEnv, tile: int) -> bytes:
    """A GLB mesh of one tile cut from the env's heightfield (world coordinates)."""
    x0, x1, y0, y1 = env.tiles.bounds[tile].tolist()
    f = env.field
    i0 = max(0, int(np.floor((x0 - f.origin[0]) / f.resolution)))
    i1 = min(f.shape[1] - 1, int(np.ceil((x1 - f.origin[0]) / f.resolution)))
    j0 = max(0, int(np.floor((y0 - f.origin[1]) / f.resolution)))
    j1 = min(f.shape[0] - 1, int(np.ceil((y1 - f.origin[1]) / f.resolution)))
    h = f.heights[j0:j1 + 1, i0:i1 + 1]
    ny, nx = h.shape
    xs = f.origin[0] + np.arange(i0, i1 + 1) * f.resolution
    ys = f.origin[1] + np.arange(j0, j1 + 1) * f.resolution
    gx, gy = np.meshgrid(xs, ys)
    verts = np.stack([gx.ravel(), gy.ravel(), h.ravel()], axis=1)
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    buf = io.BytesIO()
    trimesh.Trimesh(verts, faces, process=False).export(buf, file_type="glb")
    return buf.getvalue()


class EpisodeRecorder:
    """Writes the chosen envs of a ``ParkourEnv`` to one MCAP file, one message set per step."""

    def __init__(self, path: str | Path, env_ids: list[int], mesh_dir: str | Path | None = None):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.env_ids = [int(i) for i in env_ids]
        """Recorded envs."""
        self.mesh_dir = Path(mesh_dir) if mesh_dir is not None else None
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file)
        self._started: set[int] = set()
        self.steps = 0
        """Control steps recorded."""

    def _tile_message(self, env: ParkourEnv, i: int, ns: int) -> SceneUpdate:
        tile = int(env.tile[i])
        row, col = int(env.tiles.row[tile]), int(env.tiles.col[tile])
        model = ModelPrimitive()
        model.pose.orientation.w = 1.0
        model.scale.x = model.scale.y = model.scale.z = 1.0
        model.color.r = model.color.g = model.color.b = 0.7
        model.color.a = 1.0
        name = f"r{row:02d}_c{col:02d}_{env.tiles.type_names[int(env.tiles.type_id[tile])]}.glb"
        if self.mesh_dir is not None and (self.mesh_dir / name).exists():
            model.url = (self.mesh_dir / name).resolve().as_uri()
        else:
            model.media_type = "model/gltf-binary"
            model.data = tile_glb(env, tile)
        entity = SceneEntity(timestamp=_stamp(ns), frame_id="world", id=f"tile_{row}_{col}", models=[model])
        return SceneUpdate(entities=[entity])

    def record(self, env: ParkourEnv, reset_ids: torch.Tensor) -> None:
        """Write this step of every recorded env (call after ``env.step``)."""
        ns = int(round(self.steps * env.dt * 1e9))
        qpos = env.backend.state("qpos").cpu().numpy()
        qvel = env.backend.state("qvel").cpu().numpy()
        depth = env.get_observations().get("depth", None)
        reset = set(reset_ids.tolist())
        for i in self.env_ids:
            if i not in self._started or i in reset:
                self._writer.write_message(f"/env{i}/tile", self._tile_message(env, i, ns), ns, ns)
                self._started.add(i)
            joints = [JointState(name=n, position=float(p), velocity=float(v))
                      for n, p, v in zip(JOINT_NAMES, qpos[i, 7:], qvel[i, 6:], strict=True)]
            self._writer.write_message(f"/env{i}/joint_states", JointStates(timestamp=_stamp(ns), joints=joints), ns, ns)
            tf = FrameTransform(timestamp=_stamp(ns), parent_frame_id="world", child_frame_id=f"env{i}/pelvis")
            tf.translation.x, tf.translation.y, tf.translation.z = (float(v) for v in qpos[i, :3])
            tf.rotation.w, tf.rotation.x, tf.rotation.y, tf.rotation.z = (float(v) for v in qpos[i, 3:7])
            self._writer.write_message(f"/env{i}/base", tf, ns, ns)
            if depth is not None:
                img = depth[i, 0].cpu().numpy().astype(np.float32)
                msg = RawImage(timestamp=_stamp(ns), frame_id=f"env{i}/depth_camera", width=img.shape[1],
                               height=img.shape[0], encoding="32FC1", step=4 * img.shape[1], data=img.tobytes())
                self._writer.write_message(f"/env{i}/depth", msg, ns, ns)
            c = env.command[i].tolist()
            self._writer.write_message(f"/env{i}/command", Vector3(x=c[0], y=c[1], z=c[2]), ns, ns)
        self.steps += 1

    def close(self) -> None:
        """Finish the MCAP file."""
        if self._file.closed:
            return
        self._writer.finish()
        self._file.close()
