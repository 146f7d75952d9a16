"""One clip from keypoints to G1 reference motion: the retargeter both sources share."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.g1 import (
    DEFAULT_JOINT_POS,
    FOOT_BODIES,
    FOOT_FRAMES,
    FOOT_SPHERE_CENTERS,
    FOOT_SPHERE_RADIUS,
    JOINT_LOWER,
    JOINT_NAMES,
    JOINT_UPPER,
)
from stages.motion_retarget.config import RetargetConfig
from stages.motion_retarget.contacts import (
    FootGeometry,
    detect_contacts,
    estimate_ground,
    estimate_rest_heights,
    ground_feet,
)
from stages.motion_retarget.frames import (
    clamp_foot_to_ankle,
    foot_yaw_elevation,
    pelvis_rotation,
    shank_frames,
    torso_rotation,
)
from stages.motion_retarget.g1_sites import SITES, body_poses, default_q, g1_kinematics, site_positions
from stages.motion_retarget.ik import IkSettings, KeypointIK
from stages.motion_retarget.keypoints import KEYPOINTS, KP, SIDES, Ground, KeypointClip
from stages.motion_retarget.quality import ClipQuality, foot_skate, penetration, residuals, verdict
from stages.motion_retarget.scaling import Scaling, scale_to_g1
from stages.motion_retarget.smoothing import (
    lowpass,
    lowpass_quaternions_xyzw,
    resample_positions,
    resample_rotations,
    resample_times,
)
from stages.motion_retarget.velocities import ClipVelocities, clip_amp_states, clip_velocities

ORIENTATION_GROUP = {"pelvis": "pelvis", "torso": "torso", "left_ankle": "foot", "right_ankle": "foot",
                     "left_wrist": "hand", "right_wrist": "hand"}
"""Oriented keypoint -> orientation weight group."""


LIMIT_MARGIN = 0.02
"""Swing-foot targets stay this far inside the ankle's range (rad)."""


def position_group(k: str) -> str:
    """Weight group of a keypoint (``left_knee`` -> ``knee``)."""
    return k.split("_", 1)[1] if k.startswith(SIDES) else k


@dataclass
class RetargetedClip:
    """A clip on the G1 at the output rate, with everything the writers need."""

    name: str
    """Clip id."""
    kind: str
    """Motion type."""
    source: str
    """BVH path or ``procedural:<name>``."""
    fps: float
    """Output rate (Hz)."""
    q: np.ndarray
    """[T, 36] Pinocchio configurations (base xyz, quat x y z w, 29 joints)."""
    vel: ClipVelocities
    """Finite-difference velocities (base frame)."""
    amp: np.ndarray
    """[T, 67] AMP states."""
    contacts: np.ndarray
    """[T, 2] bool foot contacts (left, right)."""
    targets: np.ndarray
    """[T, K, 3] keypoint targets the IK tracked."""
    sole_height: np.ndarray
    """[T, 2] lowest foot sphere bottom above the terrain (m)."""
    ground: Ground
    """Terrain of the G1 clip (scaled)."""
    scaling: Scaling
    """Ratios used."""
    quality: ClipQuality
    """Figures and verdict."""

    @property
    def num_frames(self) -> int:
        """T."""
        return int(self.q.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from first to last frame."""
        return (self.num_frames - 1) / self.fps

    @property
    def kept(self) -> bool:
        """Passed every quality threshold."""
        return self.quality.kept


def g1_foot_geometry() -> FootGeometry:
    """The G1 footprint around the ankle keypoint, from the URDF contact spheres."""
    kin = g1_kinematics()
    x = FOOT_SPHERE_CENTERS[:, 0]
    # The ankle keypoint (ankle-pitch origin) sits above the ankle-roll origin; both have x ~ 0.
    return FootGeometry(back=float(-x.min() + FOOT_SPHERE_RADIUS), front=float(x.max() + FOOT_SPHERE_RADIUS),
                        half_width=float(np.abs(FOOT_SPHERE_CENTERS[:, 1]).max() + FOOT_SPHERE_RADIUS),
                        ankle_height=kin.ankle_sole_height, toe_height=kin.toe_sole_height,
                        toe_forward=float(SITES["left_toe"].offset[0]))


def _initial_q(pelvis_target: np.ndarray, pelvis_rot: np.ndarray) -> np.ndarray:
    """Default pose with the pelvis keypoint on its target and the base on its orientation target."""
    from scipy.spatial.transform import Rotation

    q = default_q()
    q[3:7] = Rotation.from_matrix(pelvis_rot).as_quat()
    q[:3] = pelvis_target - pelvis_rot @ np.asarray(SITES["pelvis"].offset)
    return q


def limit_demand(solver: KeypointIK, q: np.ndarray, tp: np.ndarray, wp: np.ndarray, tr: np.ndarray,
                 wr: np.ndarray, residual_m: float) -> np.ndarray:
    """[T, 29] how far past its limits each joint would go to track the targets (rad, >= 0).

    Frames with a keypoint residual above ``residual_m`` are solved again from their solution with
    the joint limits removed; a motion the G1 cannot make (a split with flat feet) then shows the
    range it lacks, instead of only a large residual somewhere down the chain.
    """
    out = np.zeros((q.shape[0], len(JOINT_LOWER)))
    P = site_positions(q)[:, [KP[k] for k in solver.position_keys]]
    bad = np.flatnonzero(np.linalg.norm(P - tp, axis=-1).max(axis=1) > residual_m)
    if not len(bad):
        return out
    free = KeypointIK(solver.position_keys, solver.orientation_keys, JOINT_LOWER - 2 * np.pi,
                      JOINT_UPPER + 2 * np.pi, solver.q_posture, solver.settings)
    for t in bad:
        qf, _, _ = free.solve_frame(q[t], tp[t], wp[t], tr[t], wr[t], 4 * solver.settings.max_iters)
        out[t] = np.maximum(0.0, np.maximum(JOINT_LOWER - qf[7:], qf[7:] - JOINT_UPPER))
    return out


def retarget_clip(clip: KeypointClip, cfg: RetargetConfig) -> RetargetedClip:
    """Resample, scale, ground, solve IK, smooth, differentiate and grade one keypoint clip."""
    fps = cfg.fps
    t = resample_times(clip.duration, fps)
    if len(t) < 2:
        raise ValueError(f"{clip.source}: zero-length clip after resampling to {fps} Hz "
                         f"({clip.duration:.3f} s)")
    human = resample_positions(clip.positions, clip.fps, t)
    given_rot = {k: resample_rotations(r, clip.fps, t) for k, r in clip.rotations.items()}
    present = clip.present
    T = len(t)

    # Contacts on the human, where terrain and rest heights are known.
    ground_h = clip.ground if clip.ground is not None else estimate_ground(human)
    rest = clip.foot_rest_height or estimate_rest_heights(human, ground_h)
    cc = cfg.contacts
    contacts = detect_contacts(human, fps, ground_h, rest, cc.height_m, cc.speed_mps, cc.min_duration_s)

    # Per-limb scaling; the terrain scales with the legs.
    scaled, scaling = scale_to_g1(human, present)
    ground = ground_h.scaled(scaling.root)

    # Flat-foot elevation of ankle -> toe, per foot: median over contact frames (or lowest frames).
    rest_el = np.zeros(2)
    for i, s in enumerate(SIDES):
        _, el = foot_yaw_elevation(scaled, s)
        sel = contacts[:, i] if contacts[:, i].any() else scaled[:, KP[f"{s}_ankle"], 2] <= np.percentile(
            scaled[:, KP[f"{s}_ankle"], 2], 10)
        rest_el[i] = float(np.median(el[sel]))
    foot = g1_foot_geometry()
    g = ground_feet(scaled, contacts, ground, fps, foot, rest_el)
    targets = g.positions.copy()

    # Task set: every present keypoint with a non-zero weight; orientations where given or derivable.
    w_pos = cfg.ik.position_weights
    pos_keys = [k for k in KEYPOINTS if present[KP[k]] and w_pos[position_group(k)] > 0]
    rot_targets: dict[str, np.ndarray] = {}
    rot_targets["pelvis"] = given_rot.get("pelvis", pelvis_rotation(targets))
    rot_targets["torso"] = given_rot.get("torso", torso_rotation(targets))
    ankle_pitch = (JOINT_LOWER[JOINT_NAMES.index("left_ankle_pitch_joint")] + LIMIT_MARGIN,
                   JOINT_UPPER[JOINT_NAMES.index("left_ankle_pitch_joint")] - LIMIT_MARGIN)
    ankle_roll = (JOINT_LOWER[JOINT_NAMES.index("left_ankle_roll_joint")] + LIMIT_MARGIN,
                  JOINT_UPPER[JOINT_NAMES.index("left_ankle_roll_joint")] - LIMIT_MARGIN)
    for i, s in enumerate(SIDES):
        foot_rot = g.foot_rotations[:, i].copy()
        # A swinging foot takes the human's tilt only as far as the G1 ankle reaches on the target
        # shank (real feet plantar-flex past the G1's 0.52 rad); stance feet stay flat, hard.
        swing = ~contacts[:, i]
        if swing.any() and f"{s}_ankle" not in given_rot:
            shank = shank_frames(targets[swing, KP[f"{s}_hip"]], targets[swing, KP[f"{s}_knee"]],
                                 targets[swing, KP[f"{s}_ankle"]], foot_rot[swing, :, 1])
            foot_rot[swing] = clamp_foot_to_ankle(foot_rot[swing], shank, ankle_pitch, ankle_roll)
            toe_local = np.array([foot.toe_forward, 0.0, foot.toe_height - foot.ankle_height])
            targets[swing, KP[f"{s}_toe"]] = targets[swing, KP[f"{s}_ankle"]] + foot_rot[swing] @ toe_local
        rot_targets[f"{s}_ankle"] = given_rot.get(f"{s}_ankle", foot_rot)
        if f"{s}_wrist" in given_rot:
            rot_targets[f"{s}_wrist"] = given_rot[f"{s}_wrist"]
    w_rot = cfg.ik.orientation_weights
    rot_keys = [k for k in rot_targets if w_rot[ORIENTATION_GROUP[k]] > 0]

    wp = np.tile([w_pos[position_group(k)] for k in pos_keys], (T, 1))
    wr = np.tile([w_rot[ORIENTATION_GROUP[k]] for k in rot_keys], (T, 3, 1)).transpose(0, 2, 1)  # [T, R, 3]
    for i, s in enumerate(SIDES):  # stance feet weigh more: they must stay pinned
        if f"{s}_ankle" in pos_keys:
            wp[contacts[:, i], pos_keys.index(f"{s}_ankle")] *= cfg.ik.stance_gain
        if f"{s}_ankle" in rot_keys:
            r = rot_keys.index(f"{s}_ankle")
            wr[contacts[:, i], r] *= cfg.ik.stance_gain
            # A swinging foot's heading comes from ankle -> toe, which is ill-defined once the
            # foot pitches toward vertical; holding it twists the whole leg through hip yaw.
            wr[~contacts[:, i], r, 2] *= cfg.ik.swing_foot_yaw

    ik_cfg = cfg.ik
    solver = KeypointIK(pos_keys, rot_keys, JOINT_LOWER, JOINT_UPPER, default_q(),
                        IkSettings(damping=ik_cfg.damping, posture_weight=ik_cfg.posture_weight,
                                   max_iters=ik_cfg.max_iters, first_frame_iters=ik_cfg.first_frame_iters,
                                   tol=ik_cfg.tol))
    tp = targets[:, [KP[k] for k in pos_keys]]
    tr = np.stack([rot_targets[k] for k in rot_keys], axis=1) if rot_keys else np.zeros((T, 0, 3, 3))
    q0 = _initial_q(targets[0, KP["pelvis"]], rot_targets["pelvis"][0])
    q_ik, iters, converged = solver.solve(tp, wp, tr, wr, q0)
    demand = limit_demand(solver, q_ik, tp, wp, tr, wr, cfg.quality.max_residual_m / 2)

    # Smooth joints and base, count limit excess, clip, then keep the feet above the terrain.
    q = q_ik.copy()
    q[:, :3] = lowpass(q_ik[:, :3], fps, cfg.smoothing_hz)
    q[:, 3:7] = lowpass_quaternions_xyzw(q_ik[:, 3:7], fps, cfg.smoothing_hz)
    q[:, 7:] = lowpass(q_ik[:, 7:], fps, cfg.smoothing_hz)
    # Limit excess: what smoothing pushed past a limit, or how far past one the targets ask the
    # joints to go (the limit-free re-solve of badly tracked frames), whichever is larger.
    excess = np.maximum(np.maximum(JOINT_LOWER - q[:, 7:], q[:, 7:] - JOINT_UPPER), demand)
    limit_violations = int((excess > 1e-6).sum())
    limit_excess = float(max(0.0, excess.max()))
    limit_joint = JOINT_NAMES[int(excess.max(axis=0).argmax())] if limit_excess > 0 else ""
    q[:, 7:] = np.clip(q[:, 7:], JOINT_LOWER, JOINT_UPPER)

    foot_pos, foot_rot = body_poses(q, FOOT_BODIES)
    spheres = foot_pos[:, :, None, :] + np.einsum("tfij,sj->tfsi", foot_rot, FOOT_SPHERE_CENTERS)  # [T,2,4,3]
    lift = penetration(spheres.reshape(T, -1, 3), FOOT_SPHERE_RADIUS, ground)
    q[:, 2] += lift
    spheres[..., 2] += lift[:, None, None]
    bottoms = spheres[..., 2] - FOOT_SPHERE_RADIUS
    sole_height = (bottoms - ground.height_at(spheres[..., 0], spheres[..., 1])).min(axis=-1)  # [T, 2]

    vel = clip_velocities(q, fps)
    amp = clip_amp_states(q, vel, DEFAULT_JOINT_POS)

    # Quality on the final trajectory.
    sites = site_positions(q)
    rmax, rmean = residuals(sites, targets, pos_keys)
    soles, _ = body_poses(q, FOOT_FRAMES)
    skate, skate_speed = foot_skate(soles[:, :, :2], contacts, fps)
    quality = ClipQuality(
        residual_max=rmax, residual_mean=rmean, unconverged_frames=int((~converged).sum()),
        iterations_mean=float(iters.mean()), limit_violations=limit_violations, limit_excess_max=limit_excess,
        limit_excess_joint=limit_joint,
        foot_skate_max=skate, foot_skate_speed=skate_speed,
        penetration_max=float(penetration(spheres.reshape(T, -1, 3), FOOT_SPHERE_RADIUS, ground).max()),
        ground_lift_max=float(lift.max()), contact_frac=(float(contacts[:, 0].mean()), float(contacts[:, 1].mean())))
    quality.reasons = verdict(quality, (T - 1) / fps, T, cfg.quality)
    return RetargetedClip(name=clip.name, kind=clip.kind, source=clip.source, fps=fps, q=q, vel=vel, amp=amp,
                          contacts=contacts, targets=targets, sole_height=sole_height, ground=ground,
                          scaling=scaling, quality=quality)

