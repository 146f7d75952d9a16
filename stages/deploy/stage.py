"""Entry point of the deploy stage: write the bundle, gate it sim-to-sim, publish it (or fail naming why)."""

from __future__ import annotations

import json
import sys

from shared.pipeline import lock
from shared.pipeline.context import StageContext

from .bundle_writer import finish, provenance, write_bundle
from .config import DeployConfig
from .gate import run_gate, terrain_tiles
from .runtime.bundle import SIM2SIM
from .runtime.manifest import write_manifest

BUNDLE = "bundle"
"""The folder users copy to the robot PC (the engine's log.txt stays outside it)."""
OUTPUTS = tuple(f"{BUNDLE}/{f}" for f in ("policy.onnx", "bundle.yaml", "sim2sim.json", "README.md", "manifest.json")) + (
    "gate/",)
"""What the stage writes under its output folder: the bundle, and the gate's process logs."""


class GateFailed(RuntimeError):
    """The sim-to-sim gate failed and ``require_sim2sim`` is on: nothing is published."""


def run(cfg: DeployConfig, ctx: StageContext) -> None:
    """Bundle ``cfg.policy``, run the gate on it, write sim2sim.json, the README and the manifest."""
    policy = ctx.dep(cfg.policy)
    train_cfg = ctx.dep(cfg.train_cfg) if cfg.train_cfg is not None else None
    deps = {cfg.policy: policy} | ({cfg.train_cfg: train_cfg} if train_cfg is not None else {})
    if cfg.terrain is not None:
        deps |= {cfg.terrain: ctx.dep(cfg.terrain), cfg.tiles: ctx.dep(cfg.tiles)}
    out = ctx.out(f"{BUNDLE}/x").parent
    doc = write_bundle(out, policy, train_cfg, cfg, provenance(ctx.repo_root, deps, lock.read(ctx.repo_root)))
    print(f"deploy: bundle of {doc['policy']['actor']} ({len(doc['joints'])} joints, inputs "
          f"{list(doc['policy']['inputs'])}); sim-to-sim gate, {cfg.gate.policy_s} s of policy", flush=True)
    write_manifest(out)  # the gate's runtime verifies the bundle as the robot will; rewritten at the end
    logs = ctx.out("gate/x").parent
    runs = [("flat", [])]
    if cfg.terrain is not None:
        hf, tiles = ctx.dep(cfg.terrain), ctx.dep(cfg.tiles)
        runs += [(f"{name} (tile {t})", ["--heightfield", str(hf), "--tiles", str(tiles), "--tile", str(t)])
                 for name, t in terrain_tiles(tiles, cfg.gate)]
    results = []
    for name, args in runs:
        result = run_gate(out, cfg.gate, cfg.ramp_s, args, name=name, logs=logs)
        results.append(result)
        _say(result)
        if not result["passed"]:
            break  # the verdict is decided; the remaining terrains would only cost time
    failed = [r for r in results if not r["passed"]]
    result = failed[0] if failed else results[0]
    verdict = {"passed": not failed, "reason": f"on {result['terrain']}: {result['reason']}" if failed else "",
               "runs": results,
               "gate": {"policy_s": cfg.gate.policy_s, "command": list(cfg.gate.command),
                        "latency_ms": cfg.gate.latency_ms, "deadline_ms": cfg.gate.deadline_ms,
                        "max_late_fraction": cfg.gate.max_late_fraction}}
    (out / SIM2SIM).write_text(json.dumps(verdict, indent=1) + "\n")
    if failed:
        if cfg.require_sim2sim:
            print(f"deploy: sim-to-sim gate failed: {verdict['reason']}", file=sys.stderr, flush=True)
            raise GateFailed(f"sim-to-sim gate failed {verdict['reason']} "
                             "(-s deploy.require_sim2sim=false publishes the bundle marked as failed)")
        print("deploy: publishing anyway (require_sim2sim=false); the runtime refuses --live without "
              "--accept-failed-gate", flush=True)
    finish(out, BUNDLE, "passed" if not failed else "FAILED")


def _say(result: dict) -> None:
    rt = result.get("runtime") or {}
    print(f"deploy: gate {'passed' if result['passed'] else 'FAILED'} on {result['terrain']}"
          + (f": {result['reason']}" if result["reason"] else "")
          + (f" (policy step median {rt['step_ms_median']:.3f} ms, p99 {rt['step_ms_p99']:.3f} ms, "
             f"{rt['late_steps']} late)" if rt else ""), flush=True)
