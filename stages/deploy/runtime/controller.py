"""One control tick (500 Hz): LowState in, safety, the mode's targets, the 50 Hz policy step, LowCmd out.

Pure logic, no DDS and no clock of its own (``loop.py`` drives it with monotonic time), so that tests
run it against recorded or synthetic states. In the policy mode a policy step runs on the first tick at
or after each 20 ms mark; one that ends more than ``deadline_s`` after its mark counts as late (and is
logged); a mark missed by more than a period is skipped, not caught up in a burst.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from .bundle import Bundle
from .crc import lowcmd_crc
from .depth import DepthProcessor, DepthSource
from .g1_motors import MODE_PR
from .messages import NUM_MOTORS, LowCmd_, LowState_, MotorCmd_
from .observation import ObservationBuilder
from .policy import OnnxPolicy
from .remote import Remote
from .safety import Safety, SafetyConfig
from .state_machine import Mode, StateMachine

log = logging.getLogger("deploy.runtime")
LOWCMD_DT = 0.002
"""LowCmd period (s): the G1 expects a command every 2 ms."""


class Controller:
    """The runtime's control logic over one bundle."""

    def __init__(self, bundle: Bundle, policy: OnnxPolicy, safety: SafetyConfig | None = None,
                 depth_source: DepthSource | None = None, deadline_s: float = 0.005, ramp_s: float = 2.0):
        self.bundle = bundle
        self.policy = policy
        self.cfg = safety or SafetyConfig()
        self.safety = Safety(bundle, self.cfg)
        self.obs = ObservationBuilder(bundle)
        self.sm = StateMachine(ramp_s=ramp_s)
        scale = np.maximum(np.abs(bundle.command_low), np.abs(bundle.command_high))
        self.remote = Remote(scale)
        self.uses_depth = policy.uses_depth
        self.depth_source = depth_source
        self.depth_proc = DepthProcessor(bundle.depth) if self.uses_depth else None
        self.deadline_s = deadline_s
        self.sdk_index = bundle.sdk_index
        n = len(bundle.joint_names)
        self.kp, self.kd = self.safety.kp, self.safety.kd
        # measured state (policy order) and when it arrived
        self.q = self.dq = None
        self.quat, self.gyro = np.array([1.0, 0, 0, 0]), np.zeros(3)
        self.state_time: float | None = None
        self.mode_machine = 0
        self.command = np.zeros(3)
        self.target = bundle.default_pos.copy()
        """[J] joint targets of the current mode (before the per-tick torque clip)."""
        self.last_action = np.zeros(n, np.float32)
        self.ramp_from = bundle.default_pos.copy()
        self.raw_depth: np.ndarray | None = None
        self.depth_image: np.ndarray | None = None
        self.depth_time = -np.inf
        self.ticks_in_mode = 0
        self.next_policy_t = np.inf
        self.policy_steps = 0
        self.late_steps = 0
        self.step_s: list[float] = []
        """Compute time (s) of every policy step."""

    # ------------------------------------------------------------------ inputs
    def on_lowstate(self, msg: LowState_, now: float) -> None:
        """Take a LowState: motor arrays, IMU, mode_machine, remote events."""
        motors = msg.motor_state
        q35 = np.fromiter((m.q for m in motors), float, NUM_MOTORS)
        dq35 = np.fromiter((m.dq for m in motors), float, NUM_MOTORS)
        self.q, self.dq = self.obs.joints(q35, dq35)
        self.quat = np.asarray(msg.imu_state.quaternion, float)
        self.gyro = np.asarray(msg.imu_state.gyroscope, float)
        self.mode_machine = int(msg.mode_machine)
        self.state_time = now
        for ev in self.remote.update(msg.wireless_remote):
            self.event(ev, now)
        self.command = self.remote.command

    def event(self, name: str, now: float) -> None:
        """An operator event (remote or keyboard)."""
        if name == "POLICY" and self.sm.mode is Mode.STAND and self.uses_depth and self.raw_depth is None:
            log.warning("POLICY refused: the policy needs depth and no depth frame has arrived")
            return
        if self.sm.event(name, now):
            self._entered(now)

    def _entered(self, now: float) -> None:
        """Set up the mode just entered (ramp start pose, a fresh policy history)."""
        self.ticks_in_mode = 0
        mode = self.sm.mode
        if mode is Mode.RAMP:
            self.ramp_from = self.q.copy() if self.q is not None else self.bundle.default_pos.copy()
        elif mode is Mode.POLICY:
            self.next_policy_t = now
            self.obs.reset()
            self.last_action[:] = 0.0
            self.target = self.bundle.default_pos.copy()

    def _trip(self, cause: str, now: float) -> None:
        if self.sm.trip(cause, now):
            self._entered(now)

    # ------------------------------------------------------------------ the tick
    def tick(self, now: float) -> LowCmd_ | None:
        """Advance one 2 ms tick; the LowCmd to write (None until the first LowState)."""
        if self.state_time is None:
            return None
        if self.depth_source is not None:
            frame = self.depth_source.latest()
            if frame is not None:
                self.raw_depth, self.depth_time = frame
        mode = self.sm.mode
        if mode is not Mode.DAMPING:
            age = now - self.state_time
            if age > self.cfg.watchdog_s:
                self._trip(f"LowState watchdog: newest state is {age * 1e3:.0f} ms old (> "
                           f"{self.cfg.watchdog_s * 1e3:.0f} ms)", now)
            elif mode is Mode.ZERO_TORQUE:
                cause = next(filter(None, (self.safety.check_finite(w, a) for w, a in (
                    ("joint position", self.q), ("joint velocity", self.dq), ("imu quaternion", self.quat)))), None)
                if cause:
                    self._trip(cause + " in LowState", now)
            else:
                cause = self.safety.check_state(self.quat, self.gyro, self.q, self.dq)
                if cause:
                    self._trip(cause, now)
        before = self.sm.mode
        self.sm.update(now)
        if self.sm.mode is not before:
            self._entered(now)
        mode = self.sm.mode
        if mode is Mode.RAMP:
            f = self.sm.ramp_fraction(now)
            self.target = self.ramp_from + f * (self.bundle.default_pos - self.ramp_from)
        elif mode is Mode.STAND:
            self.target = self.bundle.default_pos.copy()
        elif mode is Mode.POLICY and now >= self.next_policy_t:
            due = self.next_policy_t
            start = time.perf_counter()
            self.policy_step(now)
            compute = time.perf_counter() - start
            self.step_s.append(compute)
            late_s = (now - due) + compute  # done this long after the step was due
            if late_s > self.deadline_s:
                self.late_steps += 1
                log.warning("policy step %d late: done %.2f ms after it was due", self.policy_steps, late_s * 1e3)
            self.next_policy_t = due + self.bundle.control_dt
            if self.next_policy_t <= now:  # more than a period behind: skip, do not burst
                self.next_policy_t = now + self.bundle.control_dt
        self.ticks_in_mode += 1
        return self.lowcmd()

    def policy_step(self, now: float) -> None:
        """Observation, ONNX forward, safety: the new joint targets (policy mode, every 20 ms)."""
        self.policy_steps += 1
        command = self.safety.clamp_command(self.command)
        if self.uses_depth:
            if self.raw_depth is None or now - self.depth_time > self.cfg.depth_timeout_s:
                self._trip(f"depth frame stale ({(now - self.depth_time) * 1e3:.0f} ms old)", now)
                return
            if self.depth_image is None or (self.policy_steps - 1) % self.bundle.depth.update_every == 0:
                self.depth_image = self.depth_proc(self.raw_depth)
        frame = self.obs.frame(self.quat, self.gyro, self.q, self.dq, command, self.last_action)
        cause = self.safety.check_finite("observation", frame)
        if cause:
            self._trip(cause, now)
            return
        history = self.obs.push(frame)
        action = self.policy(history, self.depth_image)
        cause = self.safety.check_finite("policy action", action)
        if cause:
            self._trip(cause, now)
            return
        action = np.clip(action, -self.bundle.action_clip, self.bundle.action_clip)
        self.last_action = action.astype(np.float32)
        target = self.bundle.default_pos + self.bundle.action_scale * action
        b = self.bundle
        if b.gait_offsets is not None:  # a residual around the reference cycle's next frame, as the env's target
            speed = float(np.hypot(command[0], command[1]))
            amp = min(speed / b.gait_speed, 1.0) if float(np.linalg.norm(command)) > b.stand_threshold else 0.0
            amp = max(amp, b.stand_amplitude)
            target = target + amp * b.gait_offsets[self.obs.steps % len(b.gait_offsets)]
        self.target = self.safety.limit_rate(target, self.target)

    # ------------------------------------------------------------------ output
    def lowcmd(self) -> LowCmd_:
        """A fresh LowCmd for the current mode, mode_machine copied from LowState, CRC set."""
        mode = self.sm.mode
        n = len(self.sdk_index)
        zeros = np.zeros(n)
        if mode is Mode.ZERO_TORQUE:
            q, kp, kd = self.q, zeros, zeros
        elif mode is Mode.DAMPING:
            q, kp, kd = self.q, zeros, np.full(n, self.cfg.damping_kd)
        else:
            q = self.safety.clip_torque(self.target, self.q, self.dq, self.kp, self.kd)
            kp, kd = self.kp, self.kd
        if not np.isfinite(q).all():  # a NaN state in damping/zero torque: hold no position at all
            q = np.zeros(n)
        motors = [MotorCmd_() for _ in range(NUM_MOTORS)]
        for j, slot in enumerate(self.sdk_index):
            motors[slot] = MotorCmd_(mode=1, q=float(q[j]), dq=0.0, tau=0.0, kp=float(kp[j]), kd=float(kd[j]))
        cmd = LowCmd_(mode_pr=MODE_PR, mode_machine=self.mode_machine, motor_cmd=motors)
        cmd.crc = lowcmd_crc(cmd)
        return cmd

    def report(self) -> dict:
        """Counters and logs for sim2sim.json and the operator."""
        st = np.array(self.step_s) * 1e3 if self.step_s else np.zeros(1)
        return {"mode": str(self.sm.mode), "transitions": self.sm.transitions, "trips": self.sm.trips,
                "policy_steps": self.policy_steps, "late_steps": self.late_steps,
                "step_ms_median": float(np.median(st)), "step_ms_p99": float(np.percentile(st, 99)),
                "step_ms_max": float(st.max()), "limits": dict(self.safety.counts)}
