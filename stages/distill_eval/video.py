"""``python -m stages.distill_eval.video MODEL.mjb QPOS.npy OUT.mp4``: render rollouts with ``mujoco.Renderer``.

Run by recording.write_video in a child process with MUJOCO_GL set (EGL or OSMesa). One tile per env,
a camera tracking its pelvis; frames written as mp4 (mp4v) with OpenCV.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import mujoco
import numpy as np

SIZE = (320, 240)
"""Width, height (px) of one env's tile."""
EVERY = 2
"""Render every this many control steps (25 fps): llvmpipe EGL takes ~0.1 s per frame."""


def render_mp4(model: mujoco.MjModel, qpos: np.ndarray, path: Path) -> int:
    """Write qpos [T, N, nq] as an mp4 grid of N tiles; returns the frame count."""
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, SIZE[1], SIZE[0])
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = model.body("pelvis").id
    cam.distance, cam.elevation, cam.azimuth = 3.0, -20.0, 135.0
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = 1  # the G1 model's bodies are collision primitives in group 3 (hidden by default)
    n = qpos.shape[1]
    cols = min(n, 3)
    rows = -(-n // cols)
    fps = round(1.0 / (model.opt.timestep * 4 * EVERY))  # 4 physics steps per control step
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (cols * SIZE[0], rows * SIZE[1]))
    frames = range(0, len(qpos), EVERY)
    try:
        for t in frames:
            frame = np.zeros((rows * SIZE[1], cols * SIZE[0], 3), np.uint8)
            for i in range(n):
                data.qpos[:] = qpos[t, i]
                mujoco.mj_forward(model, data)
                renderer.update_scene(data, cam, scene_option=opt)
                r, c = divmod(i, cols)
                frame[r * SIZE[1]:(r + 1) * SIZE[1], c * SIZE[0]:(c + 1) * SIZE[0]] = renderer.render()
            writer.write(np.ascontiguousarray(frame[..., ::-1]))  # RGB -> OpenCV's BGR
    finally:
        writer.release()
        renderer.close()
    return len(frames)


if __name__ == "__main__":
    mjb, npy, out = sys.argv[1:4]
    render_mp4(mujoco.MjModel.from_binary_path(mjb), np.load(npy), Path(out))
