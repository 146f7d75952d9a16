"""rollouts.mcap (Foxglove) and rollouts.mp4 of a few episodes per terrain type.

The MCAP is shared/sim's ``EpisodeRecorder`` (pelvis transform, joint states, the depth image as a
foxglove.RawImage, the command, the tile mesh) plus ``/env{i}/goal``: a foxglove.SceneUpdate with a
sphere of the goal radius at the current goal. The video renders the same episodes with
``mujoco.Renderer`` (needs an offscreen GL backend: EGL or OSMesa) and writes mp4 with OpenCV.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import mujoco
import numpy as np
import torch
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive

from shared.evaluation import Cell
from shared.evaluation.protocol import Policy
from shared.g1 import build_mujoco_spec
from shared.heightfield import Heightfield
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


def render_model(field: Heightfield, bounds: np.ndarray, margin: float = 1.0) -> mujoco.MjModel:
    """The G1 model on the part of the terrain that covers the tiles ``bounds`` [K, 4] (x0, x1, y0, y1).

    The renderer draws every triangle of the hfield each frame: the whole cpu grid (2.3M cells) takes
    seconds per frame in llvmpipe, the recorded tiles' band a fraction of that. The joints are the
    env's, so the env's qpos replays on it unchanged.
    """
    x0, y0 = bounds[:, 0].min() - margin, bounds[:, 2].min() - margin
    x1, y1 = bounds[:, 1].max() + margin, bounds[:, 3].max() + margin
    ox, oy, res = field.origin[0], field.origin[1], field.resolution
    ny, nx = field.shape
    i0, i1 = max(0, int((x0 - ox) / res)), min(nx, int(np.ceil((x1 - ox) / res)) + 1)
    j0, j1 = max(0, int((y0 - oy) / res)), min(ny, int(np.ceil((y1 - oy) / res)) + 1)
    crop = Heightfield(field.heights[j0:j1, i0:i1], res, (ox + i0 * res, oy + j0 * res))
    return build_mujoco_spec(crop).compile()


def gl_backend() -> str | None:
    """A usable offscreen GL backend (MUJOCO_GL, else egl, else osmesa), or None."""
    candidates = [os.environ["MUJOCO_GL"]] if os.environ.get("MUJOCO_GL") else ["egl", "osmesa"]
    for b in candidates:
        code = (f"import os; os.environ['MUJOCO_GL']='{b}'; import mujoco; "
                "m=mujoco.MjModel.from_xml_string('<mujoco/>'); mujoco.Renderer(m, 16, 16)")
        # a missing GL library can abort the process, so the probe runs in a child
        if subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60).returncode == 0:
            return b
    return None


def write_video(model: mujoco.MjModel, qpos: np.ndarray, path: Path) -> bool:
    """Render qpos [T, N, nq] as an mp4 grid in a child process; False (and one message) if no GL backend.

    MuJoCo binds its GL platform when it is first imported (from MUJOCO_GL), and this process imported
    it long before; the child imports it with the backend found, and a GL crash cannot take the stage down.
    """
    backend = gl_backend()
    if backend is None:
        print("distill_eval: no offscreen GL backend (EGL or OSMesa): the video is skipped", flush=True)
        return False
    with tempfile.TemporaryDirectory() as tmp:
        mjb, npy = Path(tmp) / "model.mjb", Path(tmp) / "qpos.npy"
        mujoco.mj_saveModel(model, str(mjb), None)
        np.save(npy, qpos)
        env = {**os.environ, "MUJOCO_GL": backend}
        r = subprocess.run([sys.executable, "-m", "stages.distill_eval.video", str(mjb), str(npy), str(path)], env=env,
                           capture_output=True, text=True, timeout=1800)
    if r.returncode != 0:
        print(f"distill_eval: video rendering failed ({backend}): {r.stderr.strip()[-400:]}; skipped", flush=True)
        path.unlink(missing_ok=True)
        return False
    return True
