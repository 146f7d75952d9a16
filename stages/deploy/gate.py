"""The sim-to-sim gate: the bundle's runtime (its own process, ``--sim``) against the MuJoCo bridge.

Both processes talk over loopback DDS on a domain of their own; the bridge's remote script runs the
runtime through zero torque, ramp, stand, policy (``policy_s``) and stop. A run fails, naming why, if
the robot fell while the policy had it, the runtime tripped a safety check, missed its deadlines,
never reached the policy, had its LowCmd rejected (CRC, mode_machine), a process failed, or, under the
zero command, the robot walked off (``max_stand_travel_m``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .config import GateConfig


def terrain_tiles(tiles: Path, cfg: GateConfig) -> list[tuple[str, int]]:
    """(type, tile id) of one tile per terrain type: row ``terrain_row`` (or the type's last row)."""
    from shared.sim.tiles import load_tiles

    table = load_tiles(tiles)
    types = list(cfg.terrain_types) or list(table.type_names)
    unknown = [t for t in types if t not in table.type_names]
    if unknown:
        raise ValueError(f"deploy.gate.terrain_types: {unknown} not in {tiles.name} (has {list(table.type_names)})")
    out = []
    for name in types:
        ids = (table.type_id == table.type_names.index(name)).nonzero().flatten().tolist()
        rows = table.row[ids].tolist()
        row = min(cfg.terrain_row, max(rows))
        out.append((name, ids[rows.index(row)] if row in rows else ids[0]))
    return out


def _domain() -> int:
    """A DDS domain for this run (1..200): concurrent gates and tests never share one."""
    return 1 + (os.getpid() * 7 + time.monotonic_ns() // 1_000_000) % 200


def _tail(text: str, n: int = 15) -> str:
    return "\n".join(text.strip().splitlines()[-n:])


def run_gate(bundle: Path, cfg: GateConfig, ramp_s: float, terrain_args: list[str] | None = None,
             name: str = "flat", logs: Path | None = None) -> dict:
    """One gate run on one terrain; the verdict {passed, reason, bridge, runtime}; stderr of both into ``logs``."""
    domain = _domain()
    with tempfile.TemporaryDirectory(prefix="deploy_gate_") as tmp:
        tmp = Path(tmp)
        bridge_report, runtime_report = tmp / "bridge.json", tmp / "runtime.json"
        total = 0.3 + ramp_s + cfg.stand_s + cfg.policy_s + 1.5
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        repo = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join([repo, *filter(None, [os.environ.get("PYTHONPATH")])])
        bridge = subprocess.Popen(
            [sys.executable, "-m", "stages.deploy.sim_bridge", str(bundle), "--domain", str(domain),
             "--stand-s", str(cfg.stand_s), "--policy-s", str(cfg.policy_s), "--latency-ms", str(cfg.latency_ms),
             "--command", *map(str, cfg.command), "--report", str(bridge_report), *(terrain_args or [])],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
        runtime_env = dict(env)
        if cfg.runtime_python is not None:  # a robot-only venv: its own installed copy, not this checkout
            runtime_env.pop("PYTHONPATH")
        runtime = subprocess.Popen(
            [cfg.runtime_python or sys.executable, "-m", "stages.deploy.runtime", str(bundle), "--sim",
             "--domain", str(domain), "--duration", str(total + 30.0), "--deadline-ms", str(cfg.deadline_ms),
             "--wait-state-s", str(cfg.timeout_s),
             "--report", str(runtime_report)],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=runtime_env,
            cwd=tmp if cfg.runtime_python is not None else None)
        errs = {}
        for proc, key in ((runtime, "runtime"), (bridge, "bridge")):
            try:
                _, errs[key] = proc.communicate(timeout=cfg.timeout_s)
            except subprocess.TimeoutExpired:
                for p in (runtime, bridge):
                    p.kill()
                    p.communicate()
                return {"terrain": name, "passed": False, "reason": f"{key} did not finish within {cfg.timeout_s} s"}
        if logs is not None:
            logs.mkdir(parents=True, exist_ok=True)
            for key, text in errs.items():
                stem = "".join(c if c.isalnum() else "_" for c in name).strip("_")
                (logs / f"{stem}_{key}.log").write_text(text)
        rt = json.loads(runtime_report.read_text()) if runtime_report.is_file() else None
        br = json.loads(bridge_report.read_text()) if bridge_report.is_file() else None
    out = {"terrain": name, "domain": domain, "bridge": br, "runtime": rt,
           "runtime_rc": runtime.returncode, "bridge_rc": bridge.returncode}
    out["reason"] = _judge(br, rt, bridge.returncode, runtime.returncode, errs, cfg)
    out["passed"] = out["reason"] is None
    if out["passed"]:
        out["reason"] = ""
    return out


def _judge(br: dict | None, rt: dict | None, bridge_rc: int, runtime_rc: int, errs: dict, cfg: GateConfig) -> str | None:
    """The first reason the run fails, or None."""
    if rt is None:
        return f"runtime exited with code {runtime_rc} and no report:\n{_tail(errs['runtime'])}"
    if br is None:
        return f"sim bridge exited with code {bridge_rc} and no report:\n{_tail(errs['bridge'])}"
    if "error" in br:
        return f"sim bridge: {br['error']}"
    if br["fell"]:
        return f"robot fell {br['fall']['t']:.2f} s into the policy: {br['fall']['why']}"
    if rt["trips"]:
        t = rt["trips"][0]
        return f"safety trip in {t['mode']}: {t['cause']}"
    if br["bad_crc"] or br["bad_mode_machine"]:
        return f"the robot rejected LowCmd: {br['bad_crc']} bad CRC, {br['bad_mode_machine']} bad mode_machine"
    expected = int(cfg.policy_s / 0.02)
    if rt["policy_steps"] < cfg.min_policy_fraction * expected:
        modes = " -> ".join([t["to"] for t in rt["transitions"]]) or "none"
        return f"policy ran {rt['policy_steps']} of ~{expected} steps (modes: {modes})"
    if rt["late_steps"] > cfg.max_late_fraction * rt["policy_steps"]:
        return (f"policy missed deadlines: {rt['late_steps']} of {rt['policy_steps']} steps later than "
                f"{cfg.deadline_ms} ms (max share {cfg.max_late_fraction})")
    if cfg.max_stand_travel_m is not None and not any(cfg.command) and br["travel_m"] > cfg.max_stand_travel_m:
        return (f"robot walked on under the zero command: the pelvis ended {br['travel_m']:.2f} m from where the "
                f"policy took it (gate.max_stand_travel_m {cfg.max_stand_travel_m})")
    return None
