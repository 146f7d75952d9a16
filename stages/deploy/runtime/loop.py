"""The runtime's real-time loop: DDS in and out, one ``Controller.tick`` every 2 ms of wall clock."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

from . import dds
from .controller import LOWCMD_DT, Controller
from .depth import DdsDepthSource
from .messages import TOPIC_DEPTH, TOPIC_LOWSTATE, DepthFrame_, LowCmd_, LowState_
from .remote import Keyboard
from .state_machine import Mode

log = logging.getLogger("deploy.runtime")


def run_loop(ctrl: Controller, *, cmd_topic: str, domain_id: int, interface: str = dds.LOOPBACK, peer: str | None = None,
             duration_s: float | None = None, keyboard: bool = False, sim_depth: bool = False,
             damping_hold_s: float = 1.0, wait_state_s: float = 10.0, report: Path | None = None) -> dict:
    """Run until damping has been held ``damping_hold_s``, or ``duration_s`` passes (then STOP); the report."""
    dp = dds.participant(domain_id, interface, peer)
    state_in = dds.open_reader(dp, TOPIC_LOWSTATE, LowState_)
    cmd_out = dds.open_writer(dp, cmd_topic, LowCmd_)
    if sim_depth:
        ctrl.depth_source = DdsDepthSource(dds.open_reader(dp, TOPIC_DEPTH, DepthFrame_), ctrl.bundle.depth)
    kb = Keyboard() if keyboard else None
    log.info("runtime: LowCmd -> %s on %s (domain %d), waiting for %s", cmd_topic, interface, domain_id,
             TOPIC_LOWSTATE)
    t0 = time.monotonic()
    next_t = t0
    overruns = 0
    stop_sent = False
    while True:
        now = time.monotonic()
        msg = state_in.take_latest()
        if msg is not None:
            ctrl.on_lowstate(msg, now)
        elif ctrl.state_time is None and now - t0 > wait_state_s:
            raise TimeoutError(f"no LowState on {TOPIC_LOWSTATE} within {wait_state_s} s")
        if kb is not None:
            for ev in kb.poll():
                ctrl.event(ev, now)
        if duration_s is not None and now - t0 >= duration_s and not stop_sent:
            ctrl.event("STOP", now)
            stop_sent = True
        cmd = ctrl.tick(now)
        if cmd is not None:
            cmd_out.write(cmd)
        if ctrl.sm.mode is Mode.DAMPING and now - ctrl.sm.since >= damping_hold_s:
            break
        next_t += LOWCMD_DT
        slack = next_t - time.monotonic()
        if slack > 0:
            time.sleep(slack)
        elif slack < -0.05:  # more than 25 ticks behind: resynchronise instead of bursting
            overruns += 1
            next_t = time.monotonic()
    out = ctrl.report() | {"overruns": overruns, "wall_s": time.monotonic() - t0, "cmd_topic": cmd_topic}
    if report is not None:
        tmp = report.with_name(report.name + ".tmp")
        tmp.write_text(json.dumps(out, indent=1))
        tmp.replace(report)
    return out
