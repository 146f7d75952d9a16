"""The batched G1 parkour env: rsl-rl-lib 5.5.1's ``VecEnv`` over N robots on one terrain.

One robot model per env (one simulation per env in the batch, so robots never touch each
other), all stepped in one batched call per control step (physics 200 Hz, policy 50 Hz,
decimation 4). Observations, rewards, terminations and resets are vectorised torch code;
an env whose physics fails (NaN, MuJoCo error) is reset alone and counted.

Observation groups (TensorDict, float32, batch [N]):
  policy [N, 8*96], critic [N, 99], amp [N, 8*67], height_scan [N, K], depth [N, 1, 18, 32]
  (depth only with ``depth.enabled``). ``step`` returns extras with "time_outs" [N] bool,
  "log" (scalars for rsl-rl's logger), "amp_terminal" [N, 67] and "tracking_vel" [N] (this
  step's velocity-tracking score). ``reset`` restarts every env.

``step`` and ``reset`` always run under ``torch.inference_mode`` (the env never needs autograd):
rsl-rl steps it inside inference mode, and buffers made there could not be updated in place by a
later call outside it. The returned tensors are inference tensors; clone one to use it in autograd.
"""

from __future__ import annotations

import contextlib
import dataclasses

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from shared import amp_state as amp
from shared import policy_obs as pobs
from shared.g1 import (
    ACTUATORS,
    CONTROL_DT,
    DECIMATION,
    DEFAULT_BASE_HEIGHT,
    DEFAULT_JOINT_POS,
    FOOT_BODIES,
    JOINT_LOWER,
    JOINT_UPPER,
    NUM_JOINTS,
    PELVIS_BODY,
    SOFT_JOINT_LOWER,
    SOFT_JOINT_UPPER,
    TORSO_BODY,
    build_mujoco_spec,
    scaled_joint_range,
    select_joints,
)
from shared.heightfield import Heightfield
from shared.sim import commands, curriculum, gait, observations, randomization, rewards, terminations
from shared.sim.backend import add_contact_force_sensor, add_ctrl_history, make_backend
from shared.sim.config import EnvConfig
from shared.sim.depth import DepthCamera
from shared.sim.heightmap import HeightMap, scan_pattern
from shared.sim.metrics import METRICS, EpisodeMetrics
from shared.sim.reference_init import ReferenceStates
from shared.sim.rotations import quat_from_yaw, quat_mul, quat_rotate, quat_rotate_inverse, wrap_to_pi, yaw_of
from shared.sim.state import MdpState
from shared.sim.tiles import TileTable, flat_grid, load_tiles


@contextlib.contextmanager
def torch_threads(n: int):
    """Run the block with ``n`` torch intra-op threads, then restore the caller's count."""
    old = torch.get_num_threads()
    if old == n:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


CAMERA = "depth_camera"
"""Camera of the G1 model the depth group is cast from."""
IMU_SITE = "imu"
"""Site that carries the accelerometer that makes MuJoCo fill cfrc_ext."""


class ParkourEnv(VecEnv):
    """N G1 robots on the parkour terrain, as an rsl-rl-lib VecEnv."""

    def __init__(self, cfg: EnvConfig):
        self.cfg = cfg
        """The env config (rsl-rl stores it with the run)."""
        self.device = torch.device(cfg.device)
        self.num_envs = cfg.num_envs
        self.driven_ids = (None if cfg.action_joints is None else
                           torch.tensor(select_joints(cfg.action_joints, "action_joints"), device=self.device))
        """Indices of the joints the policy drives (None: all 29); ``cfg.action_joints``."""
        self.num_actions = NUM_JOINTS if self.driven_ids is None else len(self.driven_ids)
        self.dt = CONTROL_DT
        """Control step (s)."""
        self.decimation = DECIMATION
        self.max_episode_length = int(round(cfg.terminations.episode_length_s / CONTROL_DT))
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self.generator = torch.Generator(device=self.device).manual_seed(cfg.seed)
        n, dev, g = self.num_envs, self.device, self.generator

        # terrain and tiles
        tc = cfg.terrain
        if tc.heightfield is None:
            field, tiles = flat_grid(tc.flat_rows, tc.flat_cols, tc.tile_size, tc.flat_resolution, tc.flat_goal_distance)
        else:
            field, tiles = Heightfield.load(tc.heightfield), load_tiles(tc.tiles)
        self.field: Heightfield = field
        """The terrain heightfield."""
        self.hmap = HeightMap(field, dev)
        """Torch sampler of the terrain."""
        self.tiles: TileTable = tiles.to(dev)
        """Tile table (spawn poses, goals, type, difficulty)."""
        self.tile_size = float((self.tiles.bounds[0, 1] - self.tiles.bounds[0, 0]).item())

        # model and physics
        spec = build_mujoco_spec(field, friction_cone=cfg.friction_cone)
        add_contact_force_sensor(spec, IMU_SITE)
        rc = cfg.randomization
        self.engine_delay = (rc.actuator_delay and rc.actuator_delay_steps[1] > 0 and rc.delay_in_engine
                             and cfg.backend == "cpu")
        """Whether MuJoCo's actuator history applies the delay (else a ctrl schedule, one call per physics step)."""
        if self.engine_delay:
            add_ctrl_history(spec, DECIMATION)
        self.model = spec.compile()
        """The MjModel every env is a copy of."""
        self.backend = make_backend(cfg.backend, self.model, n, nthread=cfg.nthread, device=dev,
                                    persistent=cfg.persistent_physics, nconmax=cfg.warp_nconmax,
                                    njmax=cfg.warp_njmax)
        """The physics backend (all envs, one batched call)."""
        m = self.model
        body = lambda name: m.body(name).id  # noqa: E731
        self.pelvis_id, self.torso_id = body(PELVIS_BODY), body(TORSO_BODY)
        self.foot_ids = torch.tensor([body(b) for b in FOOT_BODIES], device=dev)
        colliding = sorted({int(m.geom_bodyid[i]) for i in range(m.ngeom) if m.geom_bodyid[i] > 0
                            and m.geom_conaffinity[i] > 0})
        self.terminal_ids = torch.tensor([self.torso_id, self.pelvis_id], device=dev)
        """Bodies whose contact ends an episode."""
        self.undesired_ids = torch.tensor([b for b in colliding if b not in (*self.foot_ids.tolist(), self.torso_id,
                                                                             self.pelvis_id)], device=dev)
        """Bodies whose contact is penalised (knees, shins, arms, ...)."""
        self.cam_id = m.camera(CAMERA).id

        f32 = lambda a: torch.as_tensor(a, dtype=torch.float32, device=dev)  # noqa: E731
        self.default_joint_pos = f32(DEFAULT_JOINT_POS)
        self.action_scale = f32(ACTUATORS.action_scale)
        self.kp, self.kd = f32(ACTUATORS.kp), f32(ACTUATORS.kd)
        self.joint_lower, self.joint_upper = f32(JOINT_LOWER), f32(JOINT_UPPER)
        if cfg.terminations.joint_limit_ratio is not None:
            self.trip_lower, self.trip_upper = map(f32, scaled_joint_range(cfg.terminations.joint_limit_ratio))
            """Joint readings beyond which the deploy runtime trips (and so an episode ends)."""
        self.reward_consts = {"soft_lower": f32(SOFT_JOINT_LOWER), "soft_upper": f32(SOFT_JOINT_UPPER),
                              "undesired_bodies": self.undesired_ids,
                              "contact_threshold": cfg.terminations.contact_force_threshold,
                              "stance_fraction": cfg.gait.stance_fraction}
        self.nominal = {"geom_friction": f32(m.geom_friction), "body_mass": f32(m.body_mass),
                        "body_ipos": f32(m.body_ipos)}

        # per-env buffers
        z = lambda *s, dtype=torch.float32: torch.zeros(n, *s, dtype=dtype, device=dev)  # noqa: E731
        self.actions, self.last_actions = z(NUM_JOINTS), z(NUM_JOINTS)
        self.targets = self.default_joint_pos.repeat(n, 1)
        """[N, 29] PD targets of the last step (for the actuator delay)."""
        self.joint_offsets = z(NUM_JOINTS)
        self.delay = z(dtype=torch.long)
        self.push_timer = z()
        self.command = z(3)
        self.velocity_command = z(3)
        """[N, 3] the velocity-mode command (base frame), kept between resamples."""
        self.speed_limit, self.resample_timer = z(), z()
        self.standing = z(dtype=torch.bool)
        self.velocity_mode = z(dtype=torch.bool)
        """[N] bool: this episode follows joystick-like velocity commands (else the tile's goals)."""
        self.command_level = 0.0 if cfg.commands.curriculum else 1.0
        """Command curriculum level in [0, 1] (velocity-mode ranges, ``CommandConfig.ranges``)."""
        self._curriculum_tracking: list[torch.Tensor] = []
        """Tracking scores [k] of the velocity episodes ended since the last command-curriculum decision."""
        self.episode_tracking = z()
        """[N] sum over this episode of the linear tracking score (for the command curriculum)."""
        self.goal_index = z(dtype=torch.long)
        self.goal_reached = z(dtype=torch.bool)
        """[N] the final goal of the episode has been reached."""
        self.first_goal_only = z(dtype=torch.bool)
        """[N] bool: this goal episode ends at the tile's first goal (``first_goal_fraction``)."""
        cols = self.tiles.num_cols
        self.col = torch.arange(n, device=dev) % cols
        """[N] type column of each env (fixed)."""
        self.level = torch.randint(0, min(cfg.curriculum.max_init_level, self.tiles.num_rows - 1) + 1, (n,),
                                   generator=g, device=dev)
        """[N] difficulty row of each env (moved by the curriculum)."""
        self.tile = self.tiles.grid[self.level, self.col]
        self.spawn_xy = z(2)
        self.commanded_distance = z()
        self.air_time = z(2)
        self.contact_time = z(2)
        self.prev_base_xy, self.prev_foot_xy = z(2), z(2, 2)
        self.heading_window = max(1, round(cfg.rewards.heading_window_s / CONTROL_DT))
        self.yaw_steps = z(self.heading_window)
        """[N, W] wrapped yaw change of each of the last W control steps (a ring, zero before the episode)."""
        self.prev_yaw = z()
        terms = [k for k, w in cfg.rewards.weights().items() if w != 0.0]
        self._reward_sum_buf = torch.zeros(len(terms), n, device=dev)  # [K, N]: one add per step, one mean per reset
        self.reward_sums: dict[str, torch.Tensor] = dict(zip(terms, self._reward_sum_buf, strict=True))
        """Term -> [N] weighted reward summed over the episode so far (views of one [K, N] buffer)."""
        self.unstable_total = 0
        """Envs reset because their physics failed, since construction."""
        self.metrics = EpisodeMetrics(n, len(self.tiles.type_names), self.tiles.num_rows, dev)
        ri = cfg.reference_init
        if ri.probability > 0 and ri.motions is None:
            raise ValueError("env.reference_init.motions: reference-state init (probability "
                             f"{ri.probability}) needs a motions.parquet path")
        self.ref_states = ReferenceStates(ri.motions, dev) if ri.probability > 0 else None
        self.scan_pattern = scan_pattern(cfg.observations.height_scan.size_x, cfg.observations.height_scan.size_y,
                                         cfg.observations.height_scan.resolution, dev)
        depth_gen = (torch.Generator(device=dev).manual_seed(cfg.seed + 1) if cfg.depth.noise.own_generator else g)
        # with the warp backend the depth kernels run on its device too (no pose/image round trip to the host)
        self.depth_camera = (DepthCamera(cfg.depth, self.hmap, n, depth_gen, dev, cfg.nthread,
                                         kernels="warp" if cfg.backend == "warp" else "numba")
                             if cfg.depth.enabled else None)
        self.gait_cycle = None
        """Offsets [K, 29] of the reference cycle the PD target follows (``env.gait.reference_clip``), or None."""
        gc = cfg.gait
        if gc.cycle_offsets is not None:  # resolved by the train stage (train_cfg.json)
            self.gait_cycle = torch.tensor(gc.cycle_offsets, dtype=torch.float32, device=dev)
            self.gait_speed = float(gc.cycle_speed)
        elif gc.reference_clip is not None:
            if gc.motions is None:
                raise ValueError("env.gait.motions: a reference cycle (reference_clip "
                                 f"{gc.reference_clip!r}) needs a motions.parquet path or cycle_offsets")
            ref = gait.reference_cycle(gc.motions, gc.reference_clip, int(round(gc.period_s / self.dt)))
            self.gait_cycle = torch.as_tensor(ref.offsets, device=dev)
            self.gait_speed = ref.speed
            """The reference clip's forward speed (m/s): amplitude 1 at this command."""
        self.turn_cycle, self.turn_rate = None, None
        """Offsets [K, 29] of the turn cycle at turn amplitude 1 and its yaw rate (``env.gait.turn_clips``), or None."""
        if gc.turn_clips is not None and self.gait_cycle is None:  # checked here: a -s layer may set it alone
            raise ValueError(f"env.gait.turn_clips: {gc.turn_clips} is added to the reference cycle; set "
                             "env.gait.reference_clip too")
        if gc.turn_offsets is not None:
            self.turn_cycle = torch.tensor(gc.turn_offsets, dtype=torch.float32, device=dev)
            self.turn_rate = float(gc.turn_rate)
        elif gc.turn_clips is not None:
            if gc.motions is None:
                raise ValueError(f"env.gait.motions: a turn cycle (turn_clips {gc.turn_clips}) needs a motions.parquet "
                                 "path or turn_offsets")
            turn = gait.turn_cycle(gc.motions, *gc.turn_clips, int(round(gc.period_s / self.dt)))
            self.turn_cycle = torch.as_tensor(turn.offsets, device=dev)
            self.turn_rate = turn.rate
        self.gait_clock = cfg.gait.clock
        """Whether o_t carries the gait phase (98 features instead of the paper's 96)."""
        self.policy_history = observations.History(n, pobs.HISTORY, pobs.obs_dim(self.gait_clock), dev)
        self.amp_history = observations.History(n, pobs.HISTORY, amp.AMP_DIM, dev)
        self.recorder = None
        """Optional ``recording.EpisodeRecorder`` fed every step."""
        self.last_state: MdpState | None = None
        """The state after the last step's physics, before any env was reset (evaluation reads it)."""
        self.step_observer = None
        """Optional ``observer(env, outcome)`` called every step before any env resets; ``outcome`` holds
        "state" (MdpState), "terminated", "time_out", "unstable", "near", "final_goal" [N] bool and
        "tracking_vel" [N] (distill_eval's per-episode metrics read the last step of an episode here)."""
        self._depth_image: torch.Tensor | None = None
        self._step_count = 0
        self.support = None
        """Optional ``support(env) -> (body id, [N, 6] world force and torque)``, applied to that body over
        each control step (``xfrc_applied``) and not read as contact: the train stage's assistive
        curriculum (``stages/train/assist.py``). None everywhere else (evaluation, distillation, deploy).
        Its optional ``level`` is logged, and its optional ``cost`` [N] (per second) is taken off the reward."""

        all_ids = torch.arange(n, device=dev)
        with torch_threads(cfg.torch_threads):
            self._reset_envs(all_ids)
            self._obs = self._observe(self._read_state(), all_ids)

    # ------------------------------------------------------------------ state
    def _read_state(self) -> MdpState:
        """MdpState of every env from the backend's live arrays (positions current after the step)."""
        b = self.backend
        qpos = torch.nan_to_num(b.state("qpos").float())
        qvel = torch.nan_to_num(b.state("qvel").float())
        foot_pos = b.derived("xpos")[:, self.foot_ids].float()  # [N, 2, 3]
        foot_xy = foot_pos[..., :2]
        # MuJoCo adds xfrc_applied to cfrc_ext: take it out, so that an applied wrench (the train stage's
        # assistive support, a test's scripted push) is not read as contact
        force = (b.derived("cfrc_ext")[..., 3:] - b.state("xfrc_applied")[..., :3]).float().norm(dim=-1)  # [N, nbody]
        # terrain under the pelvis and both feet in one bilinear lookup: [N, 3]
        ground = self.hmap.height_at(torch.cat([qpos[:, None, :2], foot_xy], dim=1))
        quat = qpos[:, 3:7]
        down = torch.tensor([0.0, 0.0, -1.0], device=self.device).expand(len(quat), 3)
        q = qpos[:, 7:]
        return MdpState(
            base_pos=qpos[:, :3], base_quat=quat, base_lin_vel=quat_rotate_inverse(quat, qvel[:, :3]),
            base_ang_vel=qvel[:, 3:6], projected_gravity=quat_rotate_inverse(quat, down), joint_pos=q,
            joint_pos_rel=q - self.default_joint_pos, joint_pos_obs_rel=q + self.joint_offsets - self.default_joint_pos,
            joint_vel=qvel[:, 6:],
            joint_acc=torch.nan_to_num(b.derived("qacc")[:, 6:].float()),
            torques=torch.nan_to_num(b.derived("actuator_force").float()), action=self.actions,
            last_action=self.last_actions, command=self.command,
            foot_contact=force[:, self.foot_ids] > self.cfg.terminations.contact_force_threshold,
            foot_first_contact=torch.zeros(len(q), 2, dtype=torch.bool, device=self.device),
            foot_air_time=torch.zeros(len(q), 2, device=self.device),
            foot_mode_time=torch.zeros(len(q), 2, device=self.device),
            heading_rate=torch.zeros(len(q), device=self.device),
            foot_vel_xy=(foot_xy - self.prev_foot_xy) / self.dt,
            foot_height=torch.nan_to_num(foot_pos[..., 2] - ground[:, 1:]),
            contact_force=torch.nan_to_num(force),
            gait_phase=(self.episode_length_buf.float() * (self.dt / self.cfg.gait.period_s)) % 1.0,
            terrain_height=ground[:, 0], standing=self.standing,
            moving=self.command.norm(dim=-1) > self.cfg.commands.stand_threshold,
            goal_heading_error=torch.zeros(len(q), device=self.device),
            goal_velocity=torch.zeros(len(q), device=self.device),
            goal_speed=torch.zeros(len(q), device=self.device))

    def _foot_xy(self) -> torch.Tensor:
        return self.backend.derived("xpos")[:, self.foot_ids, :2].float()

    # ------------------------------------------------------------------ VecEnv
    def get_observations(self) -> TensorDict:
        """The current observation groups."""
        return self._obs

    def set_reward_weights(self, weights: dict[str, float]) -> None:
        """Replace these reward weights from the next step on (a later training phase); the logged sums restart.

        The config is replaced, not edited, so envs built from the old one (train's EvalEnvs) keep theirs, and
        EnvConfig's checks run on the new weights.
        """
        known = self.cfg.rewards.weights()
        unknown = sorted(set(weights) - set(known))
        if unknown:
            raise KeyError(f"rewards: no reward term named {unknown} (terms: {sorted(known)})")
        rewards_cfg = dataclasses.replace(self.cfg.rewards, **{k: float(v) for k, v in weights.items()})
        self.cfg = dataclasses.replace(self.cfg, rewards=rewards_cfg)
        terms = [k for k, w in rewards_cfg.weights().items() if w != 0.0]
        self._reward_sum_buf = torch.zeros(len(terms), self.num_envs, device=self.device)
        self.reward_sums = dict(zip(terms, self._reward_sum_buf, strict=True))

    def reset(self) -> TensorDict:
        """Start a new episode in every env (same rows, fresh spawns and randomisation); the observations."""
        all_ids = torch.arange(self.num_envs, device=self.device)
        with torch.inference_mode(), torch_threads(self.cfg.torch_threads):
            self._reward_sum_buf.zero_()
            self.metrics.discard()
            self._reset_envs(all_ids)
            self._obs = self._observe(self._read_state(), all_ids)
        return self._obs

    def joint_action(self, actions: torch.Tensor) -> torch.Tensor:
        """[N, 29] the per-joint action of a policy action [N, num_actions] (held joints at 0)."""
        if self.driven_ids is None:
            return actions
        full = torch.zeros(actions.shape[0], NUM_JOINTS, dtype=actions.dtype, device=actions.device)
        full[:, self.driven_ids] = actions
        return full

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Apply actions [N, num_actions] for one control step (4 physics steps); see the module docstring."""
        with torch.inference_mode(), torch_threads(self.cfg.torch_threads):
            return self._step(actions)

    def _step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        cfg, dev, n = self.cfg, self.device, self.num_envs
        if actions.shape != (n, self.num_actions):
            raise ValueError(f"actions: expected shape {(n, self.num_actions)}, got {tuple(actions.shape)}")
        a = self.joint_action(torch.nan_to_num(actions.to(dev, torch.float32)).clamp(-cfg.action_clip,
                                                                                      cfg.action_clip))  # [N, 29]
        self.last_actions = self.actions
        self.actions = a
        # Encoder calibration offsets: the robot's PD acts on the angle it reads (true + offset), so
        # the target in true joint space is the commanded one minus the offset.
        target = self.default_joint_pos - self.joint_offsets + a * self.action_scale
        if self.gait_cycle is not None:  # the action is a residual around the reference cycle's next frame
            k = (self.episode_length_buf + 1) % len(self.gait_cycle)
            amp = gait.amplitude(self.command, self.gait_speed, cfg.commands.stand_threshold, self.turn_rate,
                                 cfg.gait.stand_amplitude)
            target = target + amp[:, None] * self.gait_cycle[k]
            if self.turn_cycle is not None:
                turn = gait.turn_amplitude(self.command, self.turn_rate, cfg.commands.stand_threshold)
                target = target + turn[:, None] * self.turn_cycle[k]
        if self.support is not None:
            body, wrench = self.support(self)
            self.backend.state("xfrc_applied")[:, body] = wrench.to(self.backend.state("xfrc_applied").dtype)
        rc = cfg.randomization
        if rc.actuator_delay and rc.actuator_delay_steps[1] > 0 and not self.engine_delay:
            sched = randomization.ctrl_schedule(self.targets, target, self.delay, self.decimation).double()
            failed = self.backend.step(self.decimation, sched)
        else:
            self.backend.state("ctrl").copy_(target)
            failed = self.backend.step(self.decimation)
        self.targets = target
        self.episode_length_buf += 1
        self._step_count += 1

        s = self._read_state()
        qvel = self.backend.state("qvel")
        unstable = failed.to(dev) | ~torch.isfinite(qvel).all(-1).to(dev) | ~torch.isfinite(
            self.backend.state("qpos")).all(-1).to(dev) | (s.joint_vel.abs().amax(-1) > cfg.terminations.max_joint_vel)

        # feet air time (before the reward reads it)
        first = s.foot_contact & (self.air_time > 0)
        s.foot_first_contact = first
        self.air_time += self.dt
        s.foot_air_time = torch.where(first, self.air_time, torch.zeros_like(self.air_time))
        self.air_time = torch.where(s.foot_contact, torch.zeros_like(self.air_time), self.air_time)
        self.contact_time = torch.where(s.foot_contact, self.contact_time + self.dt, torch.zeros_like(self.contact_time))
        s.foot_mode_time = torch.where(s.foot_contact, self.contact_time, self.air_time)

        # net heading rate over the last window (before the reward reads it)
        yaw = yaw_of(s.base_quat)
        slot = (self.episode_length_buf - 1) % self.heading_window
        self.yaw_steps[torch.arange(n, device=dev), slot] = wrap_to_pi(yaw - self.prev_yaw)
        self.prev_yaw = yaw
        s.heading_rate = self.yaw_steps.sum(-1) / (self.episode_length_buf.clamp(max=self.heading_window) * self.dt)
        if cfg.rewards.goal_heading or cfg.rewards.goal_velocity:  # only the goal terms read these fields
            self._goal_state(s, yaw)

        # terminations
        tc = cfg.terminations
        terminated = terminations.bad_orientation(s.projected_gravity, tc.max_tilt)
        terminated |= terminations.base_too_low(s.base_pos[:, 2], s.terrain_height, tc.min_base_height)
        if tc.torso_contact:
            terminated |= terminations.torso_contact(s.contact_force[:, self.terminal_ids], tc.contact_force_threshold)
        joint_trip = None
        if tc.joint_limit_ratio is not None:
            # the encoder's reading, which is what the runtime checks
            joint_trip = terminations.joint_out_of_range(s.joint_pos_obs_rel + self.default_joint_pos,
                                                         self.trip_lower, self.trip_upper)
            terminated |= joint_trip
        # Leaving the map is no failure of the policy (a velocity episode may walk 20 m): a truncation.
        outside = terminations.out_of_bounds(self.hmap.inside(s.base_pos[:, :2], cfg.terrain.border_margin))
        time_out = (terminations.timeout(self.episode_length_buf, self.max_episode_length) | outside) & ~terminated
        terminated &= ~unstable

        # rewards with the command the policy acted on
        reward, parts = rewards.compute(s, cfg.rewards, self.reward_consts | {"terminated": terminated}, self.dt)
        support_cost = getattr(self.support, "cost", None)
        if support_cost is not None:  # [N] per second: what the support charged for this step's help
            reward = reward - support_cost * self.dt
        reward = torch.where(unstable, torch.zeros_like(reward), reward)
        if parts:
            self._reward_sum_buf += torch.stack([parts[k] for k in self.reward_sums])

        # goals, metrics, command for the next step
        base_xy = s.base_pos[:, :2]
        goals = self.tiles.goals[self.tile]
        num_goals = torch.where(self.first_goal_only, 1, self.tiles.num_goals[self.tile])
        self.goal_index, final = commands.advance_goals(base_xy, goals, self.goal_index, num_goals,
                                                       cfg.commands.goal_radius)
        self.goal_reached |= final & ~unstable
        goal_xy = goals[torch.arange(n, device=dev), self.goal_index, :2]
        near = (goal_xy - base_xy).norm(dim=-1) < cfg.commands.goal_radius
        track = rewards.track_lin_vel(s.command[:, :2], s.base_lin_vel[:, :2], cfg.rewards.tracking_std)
        self.metrics.accumulate(near, track, (base_xy - self.prev_base_xy).norm(dim=-1), s.foot_contact.sum(-1) == 1)
        self.episode_tracking += track
        self.commanded_distance += s.command[:, :2].norm(dim=-1) * self.dt
        self.prev_base_xy = base_xy
        self.prev_foot_xy = self._foot_xy()
        self._update_commands(base_xy, yaw)
        s.command = self.command  # the observation carries the command for the next decision
        self._push()
        if self.step_observer is not None:
            self.step_observer(self, {"state": s, "terminated": terminated, "time_out": time_out, "unstable": unstable,
                                      "near": near, "final_goal": final, "tracking_vel": track})

        amp_terminal = observations.amp_frame(s)
        amp_terminal = torch.where(unstable[:, None], self.amp_history.buf[:, -1], amp_terminal)
        dones = terminated | time_out | unstable
        ids = dones.nonzero(as_tuple=False).flatten()
        # 0-d tensors, not floats: no device read per step (rsl-rl's logger averages tensors as they come)
        log = {"/env/unstable_resets": unstable.sum().float(), "/env/terminated": terminated.float().mean(),
               "/curriculum/mean_level": self.level.float().mean(),
               "/curriculum/command_level": self.command_level}
        if self.support is not None:
            log["/curriculum/support_level"] = torch.tensor(float(getattr(self.support, "level", 1.0)))
            if support_cost is not None:
                log["/reward/support_cost"] = (support_cost * self.dt).mean()
        if joint_trip is not None:
            log["/env/joint_limit_terminated"] = (joint_trip & ~unstable).float().mean()
        self.last_state = s
        if len(ids):
            self.unstable_total += int(unstable.sum())
            log |= self._episode_log(ids, terminated, time_out)
            self._reset_envs(ids)
            s = self._read_state()
        self._obs = self._observe(s, ids)
        if self.recorder is not None:
            self.recorder.record(self, ids)
        extras = {"time_outs": time_out, "log": log, "amp_terminal": amp_terminal, "tracking_vel": track}
        return self._obs, reward, dones, extras

    # ------------------------------------------------------------------ internals
    def _observe(self, s: MdpState, fresh: torch.Tensor) -> TensorDict:
        """Push the new frames (fill the history of just-reset envs) and assemble the groups."""
        oc = self.cfg.observations
        gen = self.generator if oc.noise else None
        noisy = oc.noise and oc.noise_scale > 0
        pf = observations.policy_frame(s, oc.noise_scale if noisy else 0.0, gen, self.gait_clock)
        af = observations.amp_frame(s)
        self.policy_history.push(pf)
        self.amp_history.push(af)
        self.policy_history.fill(fresh, pf[fresh])
        self.amp_history.fill(fresh, af[fresh])
        groups = {"policy": self.policy_history.flat(), "critic": observations.critic_frame(s, None if noisy else pf, self.gait_clock),
                  "amp": self.amp_history.flat(),
                  "height_scan": observations.height_scan(s, self.hmap, self.scan_pattern, oc.height_scan.clip)}
        if self.depth_camera is not None:
            fresh_mask = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
            fresh_mask[fresh] = True
            if self._depth_image is None or self._step_count % self.cfg.depth.update_every == 0 or len(fresh):
                cam_pos = self.backend.derived("cam_xpos")[:, self.cam_id].to(self.device)
                cam_mat = self.backend.derived("cam_xmat")[:, self.cam_id].to(self.device)
                self._depth_image = self.depth_camera.render(cam_pos, cam_mat, fresh_mask)
            groups["depth"] = self._depth_image
        return TensorDict(groups, batch_size=[self.num_envs], device=self.device)

    def _goal_state(self, s: MdpState, yaw: torch.Tensor) -> None:
        """Fill the goal terms' fields of ``s``: the bearing of the goal the policy steered to, the speed along it."""
        n = self.num_envs
        to_goal = self.tiles.goals[self.tile, self.goal_index, :2] - s.base_pos[:, :2]  # [N, 2] world
        unit = to_goal / to_goal.norm(dim=-1, keepdim=True).clamp_min(1e-6)
        world_vel = quat_rotate(s.base_quat, s.base_lin_vel)[:, :2]
        steering = ~self.velocity_mode & ~self.standing & ~self.goal_reached & s.moving
        s.goal_heading_error = torch.where(steering, wrap_to_pi(torch.atan2(to_goal[:, 1], to_goal[:, 0]) - yaw),
                                           torch.zeros(n, device=self.device))
        s.goal_velocity = torch.where(steering, (world_vel * unit).sum(-1), torch.zeros(n, device=self.device))
        s.goal_speed = torch.where(steering, self.speed_limit, torch.zeros(n, device=self.device))

    def _update_commands(self, base_xy: torch.Tensor, base_yaw: torch.Tensor) -> None:
        cc, dev = self.cfg.commands, self.device
        self.resample_timer -= self.dt
        due = (self.resample_timer <= 0).nonzero(as_tuple=False).flatten()
        if len(due):
            self.speed_limit[due] = commands.sample_speed_limit(len(due), cc, self.generator, dev)
            self.velocity_command[due] = commands.sample_velocity(len(due), cc.ranges(self.command_level),
                                                                  self.generator, dev)
            if cc.stop_fraction > 0:
                stop = torch.rand(len(due), generator=self.generator, device=dev) < cc.stop_fraction
                self.velocity_command[due[stop]] = 0.0
            self.resample_timer[due] = commands.sample_resample_time(len(due), cc, self.generator, dev)
        goal_xy = self.tiles.goals[self.tile, self.goal_index.clamp(max=self.tiles.goals.shape[1] - 1), :2]
        self.command = self._command(commands.goal_command(base_xy, base_yaw, goal_xy, self.speed_limit, cc),
                                     torch.arange(self.num_envs, device=dev))

    def _command(self, goal_cmd: torch.Tensor, ids: torch.Tensor) -> torch.Tensor:
        """[len(ids), 3] the command of envs ``ids`` from their goal command, mode and standing flag."""
        vel = self.velocity_mode[ids]
        cmd = torch.where(vel[:, None], self.velocity_command[ids], goal_cmd)
        stop = self.standing[ids] | (self.goal_reached[ids] & ~vel)
        cmd = torch.where(stop[:, None], torch.zeros_like(cmd), cmd)
        return commands.zero_small(cmd, self.cfg.commands.stand_threshold)

    def _push(self) -> None:
        rc = self.cfg.randomization
        if not rc.pushes:
            return
        self.push_timer -= self.dt
        due = (self.push_timer <= 0).nonzero(as_tuple=False).flatten()
        if len(due):
            kick = randomization.push_velocity(len(due), rc, self.generator, self.device)
            self.backend.state("qvel")[due, :2] += kick.to(self.backend.state("qvel").dtype)
            self.push_timer[due] = randomization.push_interval(len(due), rc, self.generator, self.device)

    def _episode_log(self, ids: torch.Tensor, terminated: torch.Tensor, time_out: torch.Tensor) -> dict[str, float]:
        """Scalars for rsl-rl's logger from the episodes ending now; updates the curriculum."""
        log: dict[str, float] = {}
        length_s = (self.episode_length_buf[ids].float() * self.dt).clamp(min=self.dt)
        means = (self._reward_sum_buf[:, ids] / length_s).mean(-1).tolist()
        log |= {f"/reward/{k}": m for k, m in zip(self.reward_sums, means, strict=True)}
        self._reward_sum_buf[:, ids] = 0
        success = self.goal_reached[ids] & ~terminated[ids]
        type_id = self.tiles.type_id[self.tile[ids]]
        vel = ids[self.velocity_mode[ids] & ~self.standing[ids]]
        if len(vel):
            # Over the full episode length (as legged_gym's episode sums): a robot that tracks for a
            # second and falls does not widen the ranges. Decided on batches of ending episodes.
            self._curriculum_tracking.append(self.episode_tracking[vel] / self.max_episode_length)
            if sum(len(t) for t in self._curriculum_tracking) >= self.cfg.commands.curriculum_episodes:
                self.command_level = commands.widen(self.command_level, torch.cat(self._curriculum_tracking),
                                                    self.cfg.commands)
                self._curriculum_tracking = []
        values = self.metrics.finish(ids, type_id, self.level[ids], success)
        means = torch.stack([values[k].mean() for k in METRICS]).tolist()
        log |= {f"/metrics/{k}": m for k, m in zip(METRICS, means, strict=True)}
        # per-type success in two bincounts and one read, not a masked mean per type
        names = self.tiles.type_names
        ended = torch.bincount(type_id, minlength=len(names)).tolist()
        won = torch.bincount(type_id, weights=values["success"].double(), minlength=len(names)).tolist()
        log |= {f"/metrics/{name}/success": w / e for name, e, w in zip(names, ended, won, strict=True) if e}
        cc = self.cfg.curriculum
        if cc.enabled:
            walked = (self.backend.state("qpos")[ids, :2].float() - self.spawn_xy[ids]).norm(dim=-1)
            walked = torch.nan_to_num(walked)
            self.level[ids] = curriculum.update_levels(
                self.level[ids], walked, self.commanded_distance[ids], success, self.standing[ids], self.tile_size,
                cc.promote_fraction, cc.demote_fraction, self.tiles.num_rows, self.generator)
        return log

    def _reset_envs(self, ids: torch.Tensor) -> None:
        """Start new episodes for envs ``ids``: new tile spawn, randomisation, state, buffers."""
        cfg, dev, g, k = self.cfg, self.device, self.generator, len(ids)
        rc, tc = cfg.randomization, cfg.terrain
        self.tile[ids] = self.tiles.grid[self.level[ids], self.col[ids]]
        tile = self.tile[ids]
        spawn = self.tiles.spawn[tile]
        u = lambda *shape: torch.rand(*shape, generator=g, device=dev) * 2 - 1  # noqa: E731
        xy = spawn[:, :2] + u(k, 2) * tc.spawn_xy_noise
        yaw = spawn[:, 3] + u(k) * tc.spawn_yaw_noise
        ground = self.hmap.height_at(xy)
        q = self.default_joint_pos + u(k, NUM_JOINTS) * rc.reset_joint_pos
        q = torch.minimum(torch.maximum(q, self.joint_lower), self.joint_upper)
        quat = quat_from_yaw(yaw)
        z = ground + DEFAULT_BASE_HEIGHT + 0.01
        lin, ang = u(k, 3) * rc.reset_base_vel, u(k, 3) * rc.reset_base_vel
        qd = torch.zeros(k, NUM_JOINTS, device=dev)
        if self.ref_states is not None:
            use = torch.rand(k, generator=g, device=dev) < cfg.reference_init.probability
            if use.any():
                fr = self.ref_states.sample(int(use.sum()), g)
                rs = self.ref_states
                quat[use] = quat_mul(quat[use], rs.tilt[fr])
                q[use], qd[use] = rs.joint_pos[fr], rs.joint_vel[fr]
                z[use] = ground[use] + rs.height[fr]
                lin[use] = quat_rotate(quat[use], rs.base_lin_vel[fr])
                ang[use] = rs.base_ang_vel[fr]
        b = self.backend
        b.reset(ids)
        qpos, qvel, ctrl = b.state("qpos"), b.state("qvel"), b.state("ctrl")
        qpos[ids] = torch.cat([xy, z[:, None], quat, q], dim=-1).to(qpos.dtype)
        qvel[ids] = torch.cat([lin, ang, qd], dim=-1).to(qvel.dtype)

        # per-episode randomisation
        if rc.friction:
            randomization.friction(b.model_field("geom_friction"), self.nominal["geom_friction"], ids, rc, g)
        if rc.base_mass:
            randomization.base_mass(b.model_field("body_mass"), self.nominal["body_mass"], self.pelvis_id, ids, rc, g)
        if rc.base_com:
            randomization.base_com(b.model_field("body_ipos"), self.nominal["body_ipos"], self.torso_id, ids, rc, g)
        if rc.pd_gains:
            randomization.pd_gains(b.model_field("actuator_gainprm"), b.model_field("actuator_biasprm"), self.kp,
                                   self.kd, ids, rc, g)
        if rc.base_mass or rc.base_com:
            b.model_changed(ids)
        if rc.joint_offsets:
            randomization.joint_offsets(self.joint_offsets, ids, rc, g)
        if rc.actuator_delay:
            randomization.actuator_delay(self.delay, ids, rc, g)
            if self.engine_delay:
                b.set_actuator_delay(ids, self.delay[ids])
        target = self.default_joint_pos - self.joint_offsets[ids]  # the encoders read the default pose
        ctrl[ids] = target.to(ctrl.dtype)
        self.targets[ids] = target
        if self.engine_delay:
            b.hold_ctrl_history(ids)  # a delayed first step holds the reset target, not the reset's zeros
        b.forward(ids)

        # buffers
        self.episode_length_buf[ids] = 0
        self.actions[ids] = 0
        self.last_actions[ids] = 0
        self.spawn_xy[ids] = xy
        self.prev_base_xy[ids] = xy
        self.prev_foot_xy[ids] = self._foot_xy()[ids]
        self.yaw_steps[ids] = 0
        self.prev_yaw[ids] = yaw_of(self.backend.state("qpos")[ids, 3:7].float())
        self.air_time[ids] = 0
        self.contact_time[ids] = 0
        self.episode_tracking[ids] = 0
        self.commanded_distance[ids] = 0
        self.goal_index[ids] = 0
        self.goal_reached[ids] = False
        cc = cfg.commands
        self.standing[ids] = torch.rand(k, generator=g, device=dev) < cc.standing_fraction
        self.velocity_mode[ids] = torch.rand(k, generator=g, device=dev) < cc.velocity_fraction
        if cc.first_goal_fraction > 0:  # drawn only when on, so other configs keep their random streams
            self.first_goal_only[ids] = torch.rand(k, generator=g, device=dev) < cc.first_goal_fraction
        self.velocity_command[ids] = commands.sample_velocity(k, cc.ranges(self.command_level), g, dev)
        self.speed_limit[ids] = commands.sample_speed_limit(k, cc, g, dev)
        self.resample_timer[ids] = commands.sample_resample_time(k, cc, g, dev)
        self.push_timer[ids] = randomization.push_interval(k, rc, g, dev)
        if self.depth_camera is not None:
            self.depth_camera.reset(ids)
        goal = self.tiles.goals[tile, 0, :2]
        self.command[ids] = self._command(commands.goal_command(xy, yaw, goal, self.speed_limit[ids], cc), ids)

    # ------------------------------------------------------------------ helpers for tests and tools
    def replay_reference(self, ref: ReferenceStates, frames: torch.Tensor, origins: torch.Tensor,
                         command: torch.Tensor, action: torch.Tensor, fresh: torch.Tensor) -> TensorDict:
        """Kinematic replay (behaviour cloning): set env i to reference frame ``frames[i]``, laid out from its
        tile spawn where frame ``origins[i]`` would stand, with ``command`` [N, 3] and ``action``
        [N, num_actions] as the action just applied, and observe it as a step would (no physics step,
        reward or reset).
        ``fresh`` [N] bool starts a new history, as a reset does."""
        with torch.inference_mode(), torch_threads(self.cfg.torch_threads):
            n, dev = self.num_envs, self.device
            if frames.shape != (n,) or origins.shape != (n,) or command.shape != (n, 3) or action.shape != (
                    n, self.num_actions) or fresh.shape != (n,):
                raise ValueError(f"replay_reference: expected frames/origins/fresh [{n}], command [{n}, 3], "
                                 f"action [{n}, {self.num_actions}]")
            spawn = self.tiles.spawn[self.tile]
            turn = spawn[:, 3] - ref.yaw[origins]  # the clip's heading at its origin -> the spawn's heading
            d = ref.root_xy[frames] - ref.root_xy[origins]
            c, s = torch.cos(turn), torch.sin(turn)
            xy = spawn[:, :2] + torch.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], dim=-1)
            quat = quat_mul(quat_from_yaw(ref.yaw[frames] + turn), ref.tilt[frames])
            z = self.hmap.height_at(xy) + ref.height[frames]
            all_ids = torch.arange(n, device=dev)
            b = self.backend
            b.reset(all_ids)
            qpos, qvel = b.state("qpos"), b.state("qvel")
            qpos.copy_(torch.cat([xy, z[:, None], quat, ref.joint_pos[frames]], dim=-1).to(qpos.dtype))
            qvel.copy_(torch.cat([quat_rotate(quat, ref.base_lin_vel[frames]), ref.base_ang_vel[frames],
                                  ref.joint_vel[frames]], dim=-1).to(qvel.dtype))
            b.forward(all_ids)
            self.last_actions = self.actions
            self.actions = self.joint_action(action.to(dev, torch.float32)).clone()  # updated in place later
            self.command = command.to(dev, torch.float32).clone()
            ids = fresh.nonzero(as_tuple=False).flatten()
            if self.depth_camera is not None and len(ids):
                self.depth_camera.reset(ids)
            self._obs = self._observe(self._read_state(), ids)
            return self._obs

    def inject_nan(self, env_id: int) -> None:
        """Corrupt env ``env_id``'s state with a NaN (robustness tests)."""
        self.backend.state("qvel")[env_id, 0] = float("nan")

    def metrics_summary(self) -> dict:
        """type -> row -> metric -> mean, over the episodes finished so far."""
        return self.metrics.summary(self.tiles.type_names)

    def close(self) -> None:
        """Finish a recording in progress."""
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None
