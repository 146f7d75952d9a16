"""Run a deploy bundle on the robot PC (or against the sim bridge): ``python -m stages.deploy.runtime BUNDLE``.

Dry run by default: LowCmd goes to a topic no Unitree process reads, on loopback. ``--sim`` drives the
sim bridge on loopback (rt/lowcmd, depth from the bridge). ``--live --interface eth0`` drives the robot;
it is refused when the bundle's sim-to-sim gate failed, unless ``--accept-failed-gate``.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from . import dds
from .bundle import load_bundle
from .controller import Controller
from .depth import NoCamera, RealSenseSource
from .loop import run_loop
from .manifest import BundleError
from .messages import TOPIC_DRY_RUN, TOPIC_LOWCMD
from .policy import OnnxPolicy
from .safety import SafetyConfig


def main(argv: list[str] | None = None) -> int:
    """Parse, verify the bundle, refuse what is unsafe, run."""
    ap = argparse.ArgumentParser(prog="python -m stages.deploy.runtime", description=__doc__)
    ap.add_argument("bundle", type=Path, help="the bundle folder (artifacts/deploy/ copied to the robot PC)")
    ap.add_argument("--sim", action="store_true", help="drive the sim bridge on loopback")
    ap.add_argument("--live", action="store_true", help="drive the robot: LowCmd on rt/lowcmd")
    ap.add_argument("--interface", default=None, help="robot network interface for --live (e.g. eth0)")
    ap.add_argument("--robot-ip", default=dds.ROBOT_PEER, help=f"robot peer for --live (default {dds.ROBOT_PEER})")
    ap.add_argument("--accept-failed-gate", action="store_true", help="allow --live although sim2sim.json failed")
    ap.add_argument("--domain", type=int, default=0, help="DDS domain id (default 0, as the G1)")
    ap.add_argument("--duration", type=float, default=None, help="stop (damping) after this many seconds")
    ap.add_argument("--keyboard", action="store_true", help="events from stdin: s start, p policy, q stop, e e-stop")
    ap.add_argument("--deadline-ms", type=float, default=5.0, help="a policy step later than this counts as late")
    ap.add_argument("--wait-state-s", type=float, default=30.0, help="give up when no LowState arrives this long")
    ap.add_argument("--report", type=Path, default=None, help="write the run report (JSON) here")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s", stream=sys.stderr)
    if args.sim and args.live:
        ap.error("--sim and --live exclude each other")
    try:
        bundle = load_bundle(args.bundle)
        gate = bundle.sim2sim
        if args.live:
            if args.interface is None:
                ap.error("--live needs --interface (the robot's network interface)")
            if gate is None or not gate.get("passed"):
                why = "has no sim2sim.json" if gate is None else f"failed its sim-to-sim gate: {gate.get('reason')}"
                if not args.accept_failed_gate:
                    print(f"error: refusing --live: {args.bundle} {why} (pass --accept-failed-gate to override)",
                          file=sys.stderr)
                    return 3
                logging.warning("--live with a bundle that %s (--accept-failed-gate)", why)
        policy = OnnxPolicy(bundle)
        depth_source = None
        if policy.uses_depth and not args.sim:
            try:
                depth_source = RealSenseSource(bundle.depth)
            except NoCamera as exc:
                print(f"error: the policy needs depth and there is no depth camera: {exc}; refusing to start",
                      file=sys.stderr)
                return 4
        safety = SafetyConfig.from_doc(bundle.doc.get("safety", {}))
        ctrl = Controller(bundle, policy, safety, depth_source, deadline_s=args.deadline_ms / 1e3,
                          ramp_s=float(bundle.doc["control"]["ramp_s"]))
    except BundleError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    interface = args.interface if args.live else dds.LOOPBACK
    topic = TOPIC_LOWCMD if (args.live or args.sim) else TOPIC_DRY_RUN
    report = run_loop(ctrl, cmd_topic=topic, domain_id=args.domain, interface=interface,
                      peer=args.robot_ip if args.live else None,
                      duration_s=args.duration, keyboard=args.keyboard, sim_depth=args.sim and policy.uses_depth,
                      wait_state_s=args.wait_state_s, report=args.report)
    print(f"runtime: {report['mode']}, {report['policy_steps']} policy steps, {report['late_steps']} late, "
          f"{len(report['trips'])} trip(s)", file=sys.stderr)
    return 1 if report["trips"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
