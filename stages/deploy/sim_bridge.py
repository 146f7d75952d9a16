"""The MuJoCo "robot" of the sim-to-sim gate, on the G1's own DDS topics over loopback.

Every 2 ms of wall clock: take the newest LowCmd from rt/lowcmd, drop it as the G1 does when its CRC
or mode_machine is wrong, apply it through the motor PD the drivers run (tau + kp (q - q_meas) +
kd (dq - dq_meas), MuJoCo's implicit position actuators with the command's gains, torques limited
to the actuator table's effort), step the physics (dt 2 ms), publish LowState (pelvis IMU, 35 motor
slots, wireless_remote) and, every 10th tick, the raw depth frame cast from the project's camera model
(shared/sim/depth.py, full 64x36 frame, noise off) on ``rt/deploy/depth``. Optional LowCmd latency.

The remote script presses start, A and select at fixed times after the runtime's first LowCmd, so the
gate drives the runtime through the same key bits as the real remote. Until the policy starts a
virtual gantry holds the pelvis (the robot hangs during zero torque, ramp and stand, as on the real
robot). The robot has fallen when the pelvis is < 0.5 m above the terrain or tilts > 1 rad (the
training terminations) while the policy is in control.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import torch

from shared import g1
from shared.heightfield import Heightfield
from shared.sim.config import DepthConfig, DepthNoiseConfig
from shared.sim.depth import DepthCamera
from shared.sim.heightmap import HeightMap
from shared.sim.tiles import flat_grid, load_tiles

from .runtime import dds
from .runtime.bundle import Bundle, load_bundle
from .runtime.controller import LOWCMD_DT
from .runtime.crc import lowcmd_crc
from .runtime.g1_motors import MODE_MACHINE_G1_29DOF, MODE_PR, SDK_JOINT_ORDER
from .runtime.messages import (
    NUM_MOTORS,
    TOPIC_DEPTH,
    TOPIC_LOWCMD,
    TOPIC_LOWSTATE,
    DepthFrame_,
    IMUState_,
    LowCmd_,
    LowState_,
    MotorState_,
)
from .runtime.remote import encode_remote

MIN_BASE_HEIGHT = 0.5
MAX_TILT = 1.0
DEPTH_EVERY = 10
"""Ticks between depth frames (50 Hz)."""
PRESS_S = 0.1
"""How long the script holds a key."""


@dataclass
class Script:
    """Remote presses (s after the runtime's first LowCmd) and the stick command during the policy."""

    start_at: float
    policy_at: float
    stop_at: float
    end_at: float
    sticks: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """(lx, rx, ry, ly) in [-1, 1]."""

    def remote(self, t: float) -> list[int]:
        """wireless_remote bytes at time ``t``."""
        keys = tuple(k for k, at in (("start", self.start_at), ("A", self.policy_at), ("select", self.stop_at))
                     if at <= t < at + PRESS_S)
        lx, rx, ry, ly = self.sticks if self.policy_at <= t < self.stop_at else (0.0,) * 4
        return encode_remote(keys, lx=lx, rx=rx, ry=ry, ly=ly)


def script_for(bundle: Bundle, ramp_s: float, stand_s: float, policy_s: float,
               command: tuple[float, float, float]) -> Script:
    """The gate's script: start at 0.3 s, A after the ramp and stand, select after the policy time."""
    scale = np.maximum(np.abs(bundle.command_low), np.abs(bundle.command_high))
    vx, vy, wz = (c / s if s > 0 else 0.0 for c, s in zip(command, scale, strict=True))
    start = 0.3
    policy = start + ramp_s + stand_s
    return Script(start, policy, policy + policy_s, policy + policy_s + 1.5, sticks=(-vy, -wz, 0.0, vx))


class SimRobot:
    """One G1 in MuJoCo at 500 Hz, commanded like the real one."""

    def __init__(self, field: Heightfield, spawn: tuple[float, float, float, float], bundle: Bundle,
                 latency_ticks: int = 0):
        spec = g1.build_mujoco_spec(field)
        spec.add_sensor(name="pelvis_acc", type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=g1.PELVIS_IMU_SITE)
        self.model = spec.compile()
        self.model.opt.timestep = LOWCMD_DT
        m = self.model
        names = tuple(m.actuator(i).name for i in range(m.nu))
        if names != SDK_JOINT_ORDER:
            raise RuntimeError(f"MuJoCo actuator order {names} is not the SDK motor order")
        self.data = mujoco.MjData(m)
        d = self.data
        mujoco.mj_resetDataKeyframe(m, d, m.key(g1.KEYFRAME).id)
        x, y, z, yaw = spawn
        self.field = field
        d.qpos[:3] = (x, y, z + g1.DEFAULT_BASE_HEIGHT + 0.01)
        d.qpos[3:7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        mujoco.mj_forward(m, d)
        self.gantry_pose = d.qpos[:7].copy()
        self.gantry = True
        self.effort = np.asarray(g1.ACTUATORS.effort_limit)
        self.latency_ticks = latency_ticks
        self.queue: list[LowCmd_] = []
        self.cmd: LowCmd_ | None = None
        self.bad_crc = self.bad_mode = self.applied = 0
        self.tick = 0
        self.cam_id = m.camera(g1.CAMERA).id
        self.camera = None
        if bundle.depth is not None:
            s = bundle.depth
            cfg = DepthConfig(width=s.width, height=s.height, fov_x_deg=s.fov_x_deg, fov_y_deg=s.fov_y_deg, near=s.near,
                              far=s.far, crop_top=0, crop_bottom=0, crop_left=0, crop_right=0, blur=False,
                              noise=DepthNoiseConfig(gaussian=False, dropout=False, edge_artifacts=False,
                                                     latency=False, pose_jitter=False, level=0.0))
            self.camera = DepthCamera(cfg, HeightMap(field), 1, torch.Generator().manual_seed(0), threads=1)
            self.depth_shape = (s.height, s.width)

    def receive(self, cmd: LowCmd_) -> None:
        """Accept a LowCmd as the G1 does: wrong CRC or mode_machine and it is ignored."""
        if cmd.crc != lowcmd_crc(cmd):
            self.bad_crc += 1
            return
        if cmd.mode_machine != MODE_MACHINE_G1_29DOF or cmd.mode_pr != MODE_PR:
            self.bad_mode += 1
            return
        self.queue.append(cmd)

    def step(self) -> None:
        """Apply the (delayed) newest command through the motor PD and advance 2 ms."""
        m, d = self.model, self.data
        if len(self.queue) > self.latency_ticks:
            self.cmd = self.queue[-1 - self.latency_ticks]
            self.queue = self.queue[-1 - self.latency_ticks:]
        if self.cmd is not None:
            mc = self.cmd.motor_cmd[:m.nu]
            on = np.array([c.mode == 1 for c in mc], float)
            kp = np.array([c.kp for c in mc]) * on
            kd = np.array([c.kd for c in mc]) * on
            m.actuator_gainprm[:, 0] = kp
            m.actuator_biasprm[:, 1] = -kp
            m.actuator_biasprm[:, 2] = -kd
            d.ctrl[:] = [c.q for c in mc]
            ff = (np.array([c.tau for c in mc]) + kd * np.array([c.dq for c in mc])) * on
            d.qfrc_applied[6:] = np.clip(ff, -self.effort, self.effort)
            self.applied += 1
        if self.gantry:
            d.qpos[:7], d.qvel[:6] = self.gantry_pose, 0.0
        mujoco.mj_step(m, d)
        if self.gantry:
            d.qpos[:7], d.qvel[:6] = self.gantry_pose, 0.0
        self.tick += 1

    def lowstate(self, remote: list[int]) -> LowState_:
        """LowState of the current physics state."""
        d = self.data
        quat = d.qpos[3:7]
        w, x, y, z = quat
        rpy = [math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)), math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x)))),
               math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))]
        imu = IMUState_(quaternion=quat.tolist(), gyroscope=d.qvel[3:6].tolist(),
                        accelerometer=d.sensor("pelvis_acc").data.tolist(), rpy=rpy)
        q, dq, tau = d.qpos[7:], d.qvel[6:], d.actuator_force
        motors = [MotorState_(mode=1, q=float(q[i]), dq=float(dq[i]), tau_est=float(tau[i])) for i in range(len(q))]
        motors += [MotorState_() for _ in range(NUM_MOTORS - len(q))]
        return LowState_(mode_pr=MODE_PR, mode_machine=MODE_MACHINE_G1_29DOF, tick=self.tick, imu_state=imu,
                         motor_state=motors, wireless_remote=remote)

    def depth_frame(self) -> DepthFrame_:
        """Raw depth (m) of the full camera frame from the current camera pose."""
        d = self.data
        pos = torch.as_tensor(d.cam_xpos[self.cam_id][None], dtype=torch.float32)
        mat = torch.as_tensor(d.cam_xmat[self.cam_id][None], dtype=torch.float32)
        raw = self.camera.cast(pos, mat, jitter=False)[0]
        h, w = self.depth_shape
        return DepthFrame_(tick=self.tick, width=w, height=h, depth=raw.reshape(-1).tolist())

    def fall(self) -> str | None:
        """Why the robot counts as fallen, or None."""
        d = self.data
        ground = float(self.field.height_at(d.qpos[0], d.qpos[1]))
        height = float(d.qpos[2]) - ground
        w, x, y, _ = d.qpos[3:7]
        tilt = math.acos(max(-1.0, min(1.0, 1 - 2 * (x * x + y * y))))
        if height < MIN_BASE_HEIGHT:
            return f"pelvis {height:.2f} m above the terrain (< {MIN_BASE_HEIGHT} m)"
        if tilt > MAX_TILT:
            return f"tilt {tilt:.2f} rad (> {MAX_TILT} rad)"
        return None


def terrain(heightfield: Path | None, tiles: Path | None, tile: int) -> tuple[Heightfield, tuple, str]:
    """(field, spawn (x, y, z, yaw), name): one tile of terrain_gen's grid, or a flat 8 m tile."""
    if heightfield is None:
        field, table = flat_grid(1, 1, 8.0, 0.1, 3.7)
    else:
        field, table = Heightfield.load(heightfield), load_tiles(tiles)
    sp = table.spawn[tile].tolist()
    name = "flat" if heightfield is None else f"{table.type_names[int(table.type_id[tile])]} row {int(table.row[tile])}"
    return field, tuple(sp), name


def run_bridge(bundle: Bundle, script: Script, *, domain_id: int, field: Heightfield, spawn: tuple,
               latency_ms: float = 0.0, wait_s: float = 60.0) -> dict:
    """Serve one run of the script; the report (fell, why, counters)."""
    robot = SimRobot(field, spawn, bundle, latency_ticks=int(round(latency_ms / 1e3 / LOWCMD_DT)))
    dp = dds.participant(domain_id)
    cmd_in = dds.open_reader(dp, TOPIC_LOWCMD, LowCmd_)
    state_out = dds.open_writer(dp, TOPIC_LOWSTATE, LowState_)
    depth_out = dds.open_writer(dp, TOPIC_DEPTH, DepthFrame_) if robot.camera is not None else None
    t0 = time.monotonic()
    t_ref = None  # first LowCmd
    next_t = t0
    fell = None
    overruns = 0
    start_xy = None
    min_height, max_tilt = np.inf, 0.0
    while True:
        now = time.monotonic()
        cmd = cmd_in.take_latest()
        if cmd is not None:
            robot.receive(cmd)
            if t_ref is None and robot.queue:
                t_ref = now
        if t_ref is None and now - t0 > wait_s:
            return {"error": f"no valid LowCmd on {TOPIC_LOWCMD} within {wait_s} s "
                             f"({robot.bad_crc} bad CRC, {robot.bad_mode} bad mode_machine)",
                    "bad_crc": robot.bad_crc, "bad_mode_machine": robot.bad_mode}
        t = now - t_ref if t_ref is not None else -1.0
        if robot.gantry and t >= script.policy_at:
            robot.gantry = False
            start_xy = robot.data.qpos[:2].copy()
        robot.step()
        state_out.write(robot.lowstate(script.remote(t)))
        if depth_out is not None and robot.tick % DEPTH_EVERY == 0:
            depth_out.write(robot.depth_frame())
        if script.policy_at <= t < script.stop_at:
            d = robot.data
            min_height = min(min_height, float(d.qpos[2]) - float(field.height_at(d.qpos[0], d.qpos[1])))
            max_tilt = max(max_tilt, math.acos(max(-1.0, min(1.0, 1 - 2 * (d.qpos[4] ** 2 + d.qpos[5] ** 2)))))
            why = robot.fall() if fell is None else None
            if why:
                fell = {"t": t - script.policy_at, "why": why}
        if t >= script.end_at:
            break
        next_t += LOWCMD_DT
        slack = next_t - time.monotonic()
        if slack > 0:
            time.sleep(slack)
        elif slack < -0.05:
            overruns += 1
            next_t = time.monotonic()
    travel = float(np.linalg.norm(robot.data.qpos[:2] - start_xy)) if start_xy is not None else 0.0
    return {"fell": fell is not None, "fall": fell, "min_height": float(min_height), "max_tilt": float(max_tilt),
            "travel_m": travel, "ticks": robot.tick, "commands_applied": robot.applied, "bad_crc": robot.bad_crc,
            "bad_mode_machine": robot.bad_mode, "overruns": overruns,
            "realtime_factor": robot.tick * LOWCMD_DT / max(time.monotonic() - t0, 1e-9)}


def main(argv: list[str] | None = None) -> int:
    """``python -m stages.deploy.sim_bridge BUNDLE``: serve one scripted run (or a manual session)."""
    ap = argparse.ArgumentParser(prog="python -m stages.deploy.sim_bridge", description=__doc__.split("\n\n")[0])
    ap.add_argument("bundle", type=Path)
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--heightfield", type=Path, default=None, help="terrain_gen's terrain.npz (default: flat)")
    ap.add_argument("--tiles", type=Path, default=None, help="terrain_gen's tiles.parquet (with --heightfield)")
    ap.add_argument("--tile", type=int, default=0, help="tile id to spawn on")
    ap.add_argument("--stand-s", type=float, default=0.5)
    ap.add_argument("--policy-s", type=float, default=20.0)
    ap.add_argument("--command", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("VX", "VY", "YAW"))
    ap.add_argument("--latency-ms", type=float, default=0.0)
    ap.add_argument("--report", type=Path, default=None)
    args = ap.parse_args(argv)
    if (args.heightfield is None) != (args.tiles is None):
        ap.error("--heightfield and --tiles go together")
    bundle = load_bundle(args.bundle)
    ramp_s = float(bundle.doc["control"]["ramp_s"])
    script = script_for(bundle, ramp_s, args.stand_s, args.policy_s, tuple(args.command))
    field, spawn, name = terrain(args.heightfield, args.tiles, args.tile)
    report = run_bridge(bundle, script, domain_id=args.domain, field=field, spawn=spawn, latency_ms=args.latency_ms)
    report["terrain"] = name
    text = json.dumps(report, indent=1)
    if args.report is not None:
        tmp = args.report.with_name(args.report.name + ".tmp")
        tmp.write_text(text)
        tmp.replace(args.report)
    print(text, file=sys.stderr)
    return 0 if "error" not in report else 2


if __name__ == "__main__":
    raise SystemExit(main())
