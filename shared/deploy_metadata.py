"""The deploy metadata every exported policy carries (ONNX metadata_props, FACTS §8): joint names, gains,
default pose, action scale, observation layout, control dt and the command envelope it was trained on.

Written by train's and distill's ONNX exports alike (the same export path), read by stages/deploy.
"""

from __future__ import annotations

from shared import g1, policy_obs
from shared.sim import ParkourEnv
from shared.sim.config import DepthConfig


def command_envelope(env: ParkourEnv) -> dict[str, list[float]]:
    """The velocity commands the policy was trained on (the curriculum's ranges when it stopped)."""
    cc = env.cfg.commands
    ranges = cc.ranges(env.command_level)
    return {"lin_vel_x": list(ranges["lin_vel_x"]), "lin_vel_y": list(ranges["lin_vel_y"]),
            "yaw_rate": list(ranges["yaw_rate"]), "goal_speed_max": float(cc.lin_vel_x[1]),
            "stand_threshold": float(cc.stand_threshold), "curriculum_level": float(env.command_level)}


def deploy_metadata(actor: str, depth: DepthConfig, env: ParkourEnv) -> dict:
    """What the robot side needs besides the network, at full float precision (FACTS §8)."""
    a = g1.ACTUATORS
    return {
        "command_envelope": command_envelope(env),
        "joint_names": list(g1.JOINT_NAMES),
        # the joints the action drives, in action order (env.action_joints; the rest hold the default pose)
        "action_joints": (list(g1.JOINT_NAMES) if env.driven_ids is None else
                          [g1.JOINT_NAMES[i] for i in env.driven_ids.tolist()]),
        "kp": a.kp.tolist(), "kd": a.kd.tolist(), "effort_limit": a.effort_limit.tolist(),
        "action_scale": a.action_scale.tolist(), "default_joint_pos": g1.DEFAULT_JOINT_POS.tolist(),
        "control_dt": g1.CONTROL_DT, "sim_dt": g1.SIM_DT,
        "policy_obs_layout": [list(x) for x in policy_obs.layout(env.gait_clock)],
        "policy_obs_scales": {k: policy_obs.SCALES[k] for k, _ in policy_obs.layout(env.gait_clock)},
        "gait": {"clock": env.gait_clock, "period_s": env.cfg.gait.period_s,
                 "stance_fraction": env.cfg.gait.stance_fraction}
        | ({"reference_cycle": env.gait_cycle.cpu().tolist(), "reference_speed": env.gait_speed,
            "reference_clip": env.cfg.gait.reference_clip, "stand_amplitude": env.cfg.gait.stand_amplitude}
           if env.gait_cycle is not None else {})
        | ({"turn_cycle": env.turn_cycle.cpu().tolist(), "turn_rate": env.turn_rate,
            "turn_clips": list(env.cfg.gait.turn_clips)} if env.turn_cycle is not None else {}),
        "history_frames": policy_obs.HISTORY, "actor": actor,
        "depth": {"enabled": depth.enabled, "shape": [1, 18, 32], "near": depth.near, "far": depth.far},
    }
