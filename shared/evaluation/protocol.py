"""The per-terrain evaluation protocol: episodes on a grid of (terrain type, difficulty row) cells.

Its own ``ParkourEnv`` (curriculum off, no standing episodes, depth noise from its own generator),
so evaluating never moves a training env's curriculum or metrics. Episodes stream through the
``num_envs`` env slots: the generators are seeded once with ``seed``, the first ``num_envs`` episodes
start together, and a slot whose episode ends (termination or timeout) starts the next pending one on
its cell's tile in the same step (the env's own reset), so no slot simulates an episode nobody records
while episodes are pending. (Waves that ran until their last episode ended simulated ~3x the recorded
steps: an evaluated episode lasts ~7 s of the 20 s timeout.) Only the slots with an episode ask the
policy for actions. Success: the protocol's last goal (by default the first of the tile's sequence, a
traversal across the tile) reached within the goal radius before the timeout with no termination (the
env's own rule on a tile table cut to ``protocol.goals``).

Per-episode metrics come from the env's ``step_observer`` (the state after the step, before the
env resets the ones that ended), so the last step of an episode is counted too.
"""

from __future__ import annotations

import copy
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDict

from shared.config import build, to_dict
from shared.evaluation.protocol_config import JUDGED_FALLS, Protocol
from shared.g1 import ACTUATORS, SOFT_JOINT_LOWER, SOFT_JOINT_UPPER
from shared.sim import EnvConfig, ParkourEnv
from shared.sim import terminations as term
from shared.sim.tiles import TileTable, flat_grid, load_tiles

Policy = Callable[[TensorDict], torch.Tensor]
"""observations (TensorDict [M]) -> actions [M, num_actions] (the deployment form: the mean action). The
harness asks for the M slots with an episode running; a scripted policy that reads the env instead of the
observations may answer [N, num_actions] for every slot."""

CAUSES = ("none", "timeout", "torso_contact", "tilt", "base_low", "out_of_bounds", "unstable")
"""Termination causes, in the order they are attributed when several fire on one step."""

EDGE_HEIGHT = 0.05
"""A foot counts as on a terrain edge when the terrain under its sole varies by more than this (m)."""
EDGE_RADIUS = 0.08
"""Half-size (m) of the square under a foot that is checked for an edge (about the sole's half-length)."""
TORQUE_LIMIT_FRACTION = 0.99
"""A torque at or above this share of the joint's effort limit counts as a torque-limit hit."""
PATH_EVERY = 5
"""Base xy is kept every this many control steps (10 Hz) for the trajectory plots."""




class UnreachableGoalWarning(UserWarning):
    """The protocol's goals cannot be walked within its timeout at the top commanded speed."""


@dataclass
class Cell:
    """One (type, row) cell of the grid and the tile it spawns on."""

    type: str
    row: int
    col: int
    tile: int
    episodes: int | None = None
    """Episodes of this cell, in place of the rollout's count (the protocol's ``type_episodes``)."""


def eval_env_config(env_cfg: dict[str, Any], protocol: Protocol, noise: dict[str, Any], num_envs: int,
                    nthread: int = 0) -> EnvConfig:
    """The evaluation env's config: the training env's, with the protocol's overrides and a noise setting."""
    cfg = copy.deepcopy(env_cfg)
    cfg.update(num_envs=num_envs, seed=protocol.seed, nthread=nthread)
    cfg.setdefault("curriculum", {})["enabled"] = False
    cfg.setdefault("commands", {})["standing_fraction"] = 0.0
    cfg["commands"]["velocity_fraction"] = 0.0  # every episode steers to its tile's goals
    cfg["commands"]["first_goal_fraction"] = 0.0  # the protocol's goals cut the sequence (and no draws)
    cfg.setdefault("reference_init", {})["probability"] = 0.0  # every episode starts at the spawn, default pose
    cfg["terminations"] = {**cfg.get("terminations", {}), **JUDGED_FALLS, "episode_length_s": protocol.episode_length_s}
    depth = cfg.setdefault("depth", {})
    depth["noise"] = {**depth.get("noise", {}), **noise, "own_generator": True}
    return build(EnvConfig, cfg, "distill_eval.env")


def grid_cells(tiles: TileTable, protocol: Protocol) -> list[Cell]:
    """The (type, row) cells of the protocol that the tile table has; an unknown type or row raises."""
    names = tiles.type_names
    unknown = [t for t in protocol.types if t not in names]
    if unknown:
        raise ValueError(f"distill_eval.types: unknown terrain type(s) {unknown} (the tiles have {list(names)})")
    unknown = [t for t in protocol.type_episodes if t not in names]
    if unknown:
        raise ValueError(f"distill_eval.protocol.type_episodes: unknown terrain type(s) {unknown} "
                         f"(the tiles have {list(names)})")
    bad_rows = [r for r in protocol.rows if r >= tiles.num_rows]
    if bad_rows:
        raise ValueError(f"distill_eval.rows: row(s) {bad_rows} beyond the tiles' {tiles.num_rows} rows")
    types = protocol.types or names
    rows = protocol.rows or tuple(range(tiles.num_rows))
    cells = []
    for t in types:
        col = int(tiles.col[tiles.type_id == names.index(t)][0])
        for r in rows:
            tile = int(tiles.grid[r, col])
            if tile >= 0:
                cells.append(Cell(t, int(r), col, tile, protocol.type_episodes.get(t)))
    if not cells:
        raise ValueError(f"distill_eval: no tile in types {list(types)} x rows {list(rows)}")
    return cells


class _EpisodeTracker:
    """Per-slot sums of each slot's current episode, fed by the env's step observer; hands out the pending jobs.

    The observer runs after the step and before the env resets the envs that ended, so it sees an
    episode's last step, and a slot whose episode ended gets its next job's tile (``env.col``,
    ``env.level``) in time for that reset. ``start`` then opens the new episodes' sums on the reset state.
    """

    def __init__(self, env: ParkourEnv, jobs: list[tuple[Cell, int]]):
        n, dev = env.num_envs, env.device
        z = lambda dtype=torch.float32: torch.zeros(n, dtype=dtype, device=dev)  # noqa: E731
        self.jobs = jobs
        self.next = 0
        """Index of the first job no slot has taken yet."""
        self.job = torch.full((n,), -1, dtype=torch.long)
        """[N] job of each slot's current episode (-1: idle, nothing left to run)."""
        self.queued = torch.full((n,), -1, dtype=torch.long)
        """[N] job a slot that ended this step starts after the env's reset (-1: none)."""
        self.running = z(torch.bool)
        self.ended = z(torch.bool)
        """[N] slots whose episode ended on the last step (their sums are complete until ``start``)."""
        self.steps, self.near, self.track, self.path = z(), z(), z(), z()
        self.edge_contacts, self.joint_limit_hits, self.torque_limit_hits = z(), z(), z()
        self.goals = z(torch.long)
        self.success = z(torch.bool)
        self.time_to_goal = torch.full((n,), math.nan, device=dev)
        self.goal_xy = torch.full((n, 2), math.nan, device=dev)
        """[N, 2] base xy on the step the last goal was first reached (NaN before)."""
        self.cause = z(torch.long)
        self.t = 0
        """Steps since the rollout started (every slot's clock, running or not)."""
        self.t0 = torch.zeros(n, dtype=torch.long)
        """[N] value of ``t`` when the slot's episode started."""
        self.tile = torch.zeros(n, dtype=torch.long)
        """[N] tile of the slot's episode (the env's moves on at the reset)."""
        self.prev_xy = env.backend.state("qpos")[:, :2].float().clone()
        self.start_xy = self.prev_xy.clone()
        self.end_xy = self.prev_xy.clone()
        """[N, 2] base xy on the episode's last step (held once it has ended)."""
        self.hist = torch.zeros(64, n, 2, device=dev)
        """[K, N, 2] every slot's base xy at t = PATH_EVERY, 2 PATH_EVERY, ... (the 10 Hz path clock)."""
        self.nhist = 0
        self.soft_lower = torch.as_tensor(SOFT_JOINT_LOWER, dtype=torch.float32, device=dev)
        self.soft_upper = torch.as_tensor(SOFT_JOINT_UPPER, dtype=torch.float32, device=dev)
        self.effort = torch.as_tensor(ACTUATORS.effort_limit, dtype=torch.float32, device=dev)
        r = EDGE_RADIUS
        self.edge_offsets = torch.tensor([[0, 0], [r, 0], [-r, 0], [0, r], [0, -r], [r, r], [-r, -r], [r, -r],
                                          [-r, r]], dtype=torch.float32, device=dev)  # [P, 2]

    def take(self, slots: torch.Tensor) -> torch.Tensor:
        """[len(slots)] the next pending jobs for ``slots`` in slot order (-1 once none is left)."""
        k = min(len(slots), len(self.jobs) - self.next)
        out = torch.full((len(slots),), -1, dtype=torch.long)
        out[:k] = torch.arange(self.next, self.next + k)
        self.next += k
        return out

    def place(self, env: ParkourEnv, slots: torch.Tensor, jobs: torch.Tensor) -> None:
        """Point ``slots`` at their jobs' tiles (read by the env's next reset of them)."""
        for i, j in zip(slots.tolist(), jobs.tolist(), strict=True):
            if j >= 0:
                cell = self.jobs[j][0]
                env.col[i], env.level[i] = cell.col, cell.row

    def start(self, env: ParkourEnv, slots: torch.Tensor, jobs: torch.Tensor) -> None:
        """Open the episodes of ``jobs`` on ``slots`` from the env's (just reset) state; -1 leaves a slot idle."""
        for i, j in zip(slots.tolist(), jobs.tolist(), strict=True):
            if j >= 0 and int(env.tile[i]) != self.jobs[j][0].tile:
                c = self.jobs[j][0]
                raise RuntimeError(f"env {i} spawned on tile {int(env.tile[i])}, expected {c.tile} ({c.type} row {c.row})")
        dev = self.steps.device
        s = slots.to(dev)
        qpos = env.backend.state("qpos")
        xy = qpos[slots.to(qpos.device), :2].float().to(dev)
        for buf in (self.steps, self.near, self.track, self.path, self.edge_contacts, self.joint_limit_hits,
                    self.torque_limit_hits, self.goals, self.success, self.cause):
            buf[s] = 0
        self.time_to_goal[s] = math.nan
        self.goal_xy[s] = math.nan
        self.prev_xy[s], self.start_xy[s], self.end_xy[s] = xy, xy, xy
        self.job[slots] = jobs
        self.t0[slots] = self.t
        self.tile[slots] = env.tile[slots.to(env.tile.device)].cpu()
        self.running[s] = (jobs >= 0).to(dev)

    def __call__(self, env: ParkourEnv, out: dict[str, Any]) -> None:
        s, run = out["state"], self.running
        self.t += 1
        xy = s.base_pos[:, :2]
        if self.t % PATH_EVERY == 0:
            if self.nhist == len(self.hist):
                self.hist = torch.cat([self.hist, torch.zeros_like(self.hist)])
            self.hist[self.nhist] = xy
            self.nhist += 1
        self.ended = torch.zeros_like(run)
        if not run.any():
            return
        f = run.float()
        self.steps += f
        self.near += f * out["near"].float()
        self.track += f * out["tracking_vel"]
        self.path += f * (xy - self.prev_xy).norm(dim=-1)
        self.prev_xy = xy.clone()
        self.end_xy = torch.where(run[:, None], xy, self.end_xy)
        feet = env.backend.derived("xpos")[:, env.foot_ids, :2].float()  # [N, 2, 2]
        ground = env.hmap.height_at(feet[:, :, None, :] + self.edge_offsets)  # [N, 2, P]
        on_edge = (ground.amax(-1) - ground.amin(-1)) > EDGE_HEIGHT
        self.edge_contacts += f * (on_edge & s.foot_contact).sum(-1).float()
        q = s.joint_pos
        self.joint_limit_hits += f * ((q < self.soft_lower) | (q > self.soft_upper)).any(-1).float()
        self.torque_limit_hits += f * (s.torques.abs() >= TORQUE_LIMIT_FRACTION * self.effort).any(-1).float()
        num_goals = env.tiles.num_goals[env.tile]
        reached = torch.where(env.goal_reached, num_goals, env.goal_index)
        self.goals = torch.where(run, torch.maximum(self.goals, reached), self.goals)
        first = run & env.goal_reached & self.time_to_goal.isnan()
        self.time_to_goal = torch.where(first, self.steps * env.dt, self.time_to_goal)
        self.goal_xy = torch.where(first[:, None], xy, self.goal_xy)

        terminated, time_out, unstable = out["terminated"], out["time_out"], out["unstable"]
        cause = torch.zeros_like(self.cause)
        tc = env.cfg.terminations
        checks = [(time_out, 1),
                  (term.out_of_bounds(env.hmap.inside(xy, env.cfg.terrain.border_margin)), 5),
                  (term.base_too_low(s.base_pos[:, 2], s.terrain_height, tc.min_base_height), 4),
                  (term.bad_orientation(s.projected_gravity, tc.max_tilt), 3),
                  (term.torso_contact(s.contact_force[:, env.terminal_ids], tc.contact_force_threshold)
                   if tc.torso_contact else torch.zeros_like(run), 2),
                  (unstable, 6)]
        for hit, code in checks:  # later checks win: torso contact over tilt over height, unstable over all
            cause = torch.where(hit, torch.full_like(cause, code), cause)
        ended = run & (terminated | time_out | unstable)
        self.cause = torch.where(ended, cause, self.cause)
        self.success = torch.where(ended, env.goal_reached & ~terminated & ~unstable, self.success)
        self.running = run & ~ended
        self.ended = ended
        if ended.any():  # the env resets exactly these (its dones) after this call: on the next jobs' tiles
            slots = ended.nonzero(as_tuple=False).flatten().cpu()
            self.queued[slots] = self.take(slots)
            self.place(env, slots, self.queued[slots])


def episode_jobs(cells: list[Cell], episodes: int) -> list[tuple[Cell, int]]:
    """[(cell, episode index)] in cell order: ``episodes`` per cell, or the cell's own count."""
    return [(c, e) for c in cells for e in range(episodes if c.episodes is None else c.episodes)]


def rollout(env: ParkourEnv, policy: Policy, cells: list[Cell], episodes: int, seed: int) -> list[dict[str, Any]]:
    """Run ``episodes`` per cell (or the cell's own count) on ``env``'s slots; one dict of metrics per episode
    (cell order, then episode)."""
    n = env.num_envs
    jobs = episode_jobs(cells, episodes)
    env.generator.manual_seed(seed)
    if env.depth_camera is not None and env.depth_camera.generator is not env.generator:
        env.depth_camera.generator.manual_seed(seed + 1_000_003)
    tracker = _EpisodeTracker(env, jobs)
    slots = torch.arange(n)
    first = tracker.take(slots)
    # slots beyond the jobs sit on the first job's tile, idle (simulated, given zero actions, not recorded)
    tracker.place(env, slots, torch.where(first >= 0, first, 0))
    obs = env.reset()
    tracker.start(env, slots, first)
    records: list[dict[str, Any]] = []
    env.step_observer = tracker
    try:
        with torch.inference_mode():
            while tracker.running.any():
                run = tracker.running
                if bool(run.all()):
                    actions = policy(obs).to(env.device)
                else:  # only the slots with an episode ask the policy (the tail, and idle slots)
                    asked = policy(obs[run]).to(env.device)
                    actions = torch.zeros(n, env.num_actions, device=env.device)
                    # a scripted policy that reads the env, not the observations, answers for every slot
                    actions[run] = asked[run] if len(asked) == n else asked
                obs, *_ = env.step(actions)
                if bool(tracker.ended.any()):
                    done = tracker.ended.nonzero(as_tuple=False).flatten().cpu()
                    records += _records(env, tracker, done, seed)
                    tracker.start(env, done, tracker.queued[done])
                    tracker.queued[done] = -1
    finally:
        env.step_observer = None
    env.reset()  # leave no half-evaluated episode behind
    records.sort(key=lambda r: r["_job"])
    for r in records:
        del r["_job"]
    return records


def _records(env: ParkourEnv, t: _EpisodeTracker, slots: torch.Tensor, seed: int) -> list[dict[str, Any]]:
    """The finished episodes of ``slots`` (their sums complete, before ``start`` opens the next)."""
    dev = t.steps.device
    s = slots.to(dev)
    steps = t.steps[s].clamp(min=1)
    tile = t.tile[slots].to(env.tiles.goals.device)
    start, end = t.start_xy[s].cpu(), t.end_xy[s].cpu()  # [M, 2]
    # the protocol's last goal (the table is cut to protocol.goals): how much nearer the episode ended than it began
    goal = env.tiles.goals[tile, env.tiles.num_goals[tile] - 1, :2].cpu()  # [M, 2]
    progress = ((goal - start).norm(dim=-1) - (goal - end).norm(dim=-1)).tolist()
    # after the goal the command is zero: a robot that stops moves ~0 m/s (NaN: never arrived, or no step since)
    after = t.steps[s] * env.dt - t.time_to_goal[s]
    walk_on = torch.where(after > 0, (t.end_xy[s] - t.goal_xy[s]).norm(dim=-1) / after.clamp_min(env.dt),
                          torch.full_like(after, math.nan)).tolist()
    hist = t.hist[:t.nhist].cpu()
    out = []
    for m, i in enumerate(slots.tolist()):
        cell, ep = t.jobs[int(t.job[i])]
        t0, t1 = int(t.t0[i]), t.t
        # the path: the spawn, the 10 Hz samples within the episode, its last position (if not just sampled)
        path = torch.cat([start[m:m + 1], hist[t0 // PATH_EVERY:t1 // PATH_EVERY, i],
                          end[m:m + 1] if t1 % PATH_EVERY else start[:0]])
        out.append({
            "_job": int(t.job[i]), "terrain_type": cell.type, "row": cell.row, "difficulty": float(env.tiles.difficulty[cell.tile]),
            "episode": ep, "seed": seed, "start_step": t0, "env_slot": i,
            "success": bool(t.success[i]), "goals_reached": int(t.goals[i]),
            "num_goals": int(env.tiles.num_goals[cell.tile]),
            "target_near_ratio": float(t.near[i] / steps[m]), "tracking_vel": float(t.track[i] / steps[m]),
            "distance": float(t.path[i]), "progress": progress[m], "time_to_goal": float(t.time_to_goal[i]),
            "speed_after_goal": walk_on[m],
            "duration_s": float(t.steps[i] * env.dt), "termination": CAUSES[int(t.cause[i])],
            "edge_contacts_per_step": float(t.edge_contacts[i] / steps[m]),
            "joint_limit_hits": int(t.joint_limit_hits[i]), "torque_limit_hits": int(t.torque_limit_hits[i]),
            "path_x": path[:, 0].tolist(), "path_y": path[:, 1].tolist(),
        })
    return out


@dataclass
class EvalRun:
    """An evaluation env built for one noise setting, with its cells."""

    env: ParkourEnv
    cells: list[Cell] = field(default_factory=list)


def make_eval_env(env_cfg: dict[str, Any], protocol: Protocol, noise: dict[str, Any], nthread: int = 0) -> EvalRun:
    """Build the evaluation env (sized to the protocol's episode count, at most ``num_envs``) and its cells."""
    cfg = eval_env_config(env_cfg, protocol, noise, 1, nthread)
    tc = cfg.terrain
    if tc.heightfield is None:
        tiles = flat_grid(tc.flat_rows, tc.flat_cols, tc.tile_size, tc.flat_resolution, tc.flat_goal_distance)[1]
    else:
        tiles = load_tiles(tc.tiles)
    cells = grid_cells(tiles, protocol)
    counted = tiles.first_goals(protocol.goals)
    _check_reachable(counted, cells, protocol, cfg)
    n = min(protocol.num_envs, len(episode_jobs(cells, protocol.episodes)))
    env = ParkourEnv(eval_env_config(env_cfg, protocol, noise, n, nthread))
    env.tiles = counted.to(env.device)  # the env's own table, cut: success, goal commands and records read it
    return EvalRun(env, cells)


def _check_reachable(tiles: TileTable, cells: list[Cell], protocol: Protocol, cfg: EnvConfig) -> None:
    """Warn when no policy could succeed: the goals too far for the timeout at the top commanded speed.

    A warning, not an error: short episodes are how smoke runs and tests exercise the harness, and they
    still measure survival, tracking and distance; a full run's success of 0 by construction is the trap.
    """
    speed = cfg.commands.lin_vel_x[1]  # goal mode's top commanded forward speed
    path = tiles.min_goal_path(cfg.commands.goal_radius)
    for c in cells:
        need = float(path[c.tile]) / speed
        if need > protocol.episode_length_s:
            warnings.warn(
                f"distill_eval.protocol.goals: {int(tiles.num_goals[c.tile])} goal(s) on the {c.type} row {c.row} "
                f"tile are at least a {float(path[c.tile]):.1f} m walk, {need:.1f} s at the top commanded "
                f"{speed:g} m/s, beyond episode_length_s {protocol.episode_length_s:g}: no policy can succeed "
                "there, so its success is 0 by construction", UnreachableGoalWarning, stacklevel=3)
            return


def protocol_dict(p: Protocol) -> dict[str, Any]:
    """The protocol as plain data (for the table's metadata)."""
    return to_dict(p)
