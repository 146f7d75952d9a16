"""rollouts.mcap (Foxglove) and rollouts.mp4 of a few episodes per terrain type.

The MCAP is shared/sim's ``EpisodeRecorder`` (pelvis transform, joint states, the depth image as a
foxglove.RawImage, the command, the tile mesh) plus ``/env{i}/goal``: a foxglove.SceneUpdate with a
sphere of the goal radius at the current goal. The video renders the same episodes with
``mujoco.Renderer`` (needs an offscreen GL backend: EGL or OSMesa) and writes mp4 with OpenCV.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np
import torch
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive

from shared.evaluation import Cell
from shared.evaluation.protocol import Policy
from shared.sim import ParkourEnv
from shared.sim.recording import EpisodeRecorder, _stamp


class GoalRecorder(EpisodeRecorder):
    """EpisodeRecorder that also writes the current goal of every recorded env."""

    def record(self, env: ParkourEnv, reset_ids: torch.Tensor) -> None:
        """The base recorder's messages, then ``/env{i}/goal``."""
        ns = int(round(self.steps * env.dt * 1e9))
        super().record(env, reset_ids)
        r = 2 * env.cfg.commands.goal_radius
        for i in self.env_ids:
            g = env.tiles.goals[env.tile[i], env.goal_index[i]].tolist()
            sphere = SpherePrimitive()
            sphere.pose.position.x, sphere.pose.position.y, sphere.pose.position.z = g
            sphere.pose.orientation.w = 1.0
            sphere.size.x = sphere.size.y = sphere.size.z = r
            sphere.color.g, sphere.color.a = 0.8, 0.5
            entity = SceneEntity(timestamp=_stamp(ns), frame_id="world", id=f"goal_env{i}", spheres=[sphere])
            self._writer.write_message(f"/env{i}/goal", SceneUpdate(entities=[entity]), ns, ns)


def record_rollouts(env: ParkourEnv, policy: Policy, cells: list[Cell], steps: int, mcap: Path) -> np.ndarray:
    """Roll ``policy`` out on one env per cell for ``steps`` steps into ``mcap``; qpos [steps, N, nq] for video."""
    n = env.num_envs
    slots = (cells * n)[:n]
    env.col[:] = torch.tensor([c.col for c in slots])
    env.level[:] = torch.tensor([c.row for c in slots])
    env.generator.manual_seed(0)
    obs = env.reset()
    env.recorder = GoalRecorder(mcap, list(range(n)))
    qpos = []
    try:
        with torch.inference_mode():
            for _ in range(steps):
                obs, *_ = env.step(policy(obs))
                qpos.append(env.backend.state("qpos").cpu().numpy().copy())
    finally:
        env.close()
    return np.stack(qpos)


def gl_backend() -> str | None:
    """A usable offscreen GL backend (MUJOCO_GL, else egl, else osmesa), or None."""
    candidates = [os.environ["MUJOCO_GL"]] if os.environ.get("MUJOCO_GL") else ["egl", "osmesa"]
    for b in candidates:
        code = (f"import os; os.environ['MUJOCO_GL']='{b}'; import mujoco; "
                "m=mujoco.MjModel.from_xml_string('<mujoco/>'); mujoco.Renderer(m, 16, 16)")
        # a missing GL library can abort the process, so the probe runs in a child
        import subprocess
        import sys

        if subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60).returncode == 0:
            return b
    return None


def write_video(model: mujoco.MjModel, qpos: np.ndarray, path: Path, fps: int = 50, size=(480, 360)) -> bool:
    """Render qpos [T, N, nq] (one tile per env, tracked from behind) as an mp4 grid; False if no GL backend."""
    backend = gl_backend()
    if backend is None:
        print("distill_eval: no offscreen GL backend (EGL or OSMesa): rollouts.mp4 skipped", flush=True)
        return False
    os.environ["MUJOCO_GL"] = backend
    import cv2

    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, size[1], size[0])
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = model.body("pelvis").id
    cam.distance, cam.elevation, cam.azimuth = 3.0, -20.0, 135.0
    n = qpos.shape[1]
    cols = min(n, 3)
    rows = -(-n // cols)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (cols * size[0], rows * size[1]))
    try:
        for t in range(len(qpos)):
            frame = np.zeros((rows * size[1], cols * size[0], 3), np.uint8)
            for i in range(n):
                data.qpos[:] = qpos[t, i]
                mujoco.mj_forward(model, data)
                renderer.update_scene(data, cam)
                r, c = divmod(i, cols)
                frame[r * size[1]:(r + 1) * size[1], c * size[0]:(c + 1) * size[0]] = renderer.render()
            writer.write(frame[..., ::-1])
    finally:
        writer.release()
        renderer.close()
    return True
