"""Built-in reference motions from a footstep-driven gait model, at human scale.

The default pipeline needs no external data: these clips give the AMP
discriminator standing, walking (several speeds, turns), jogging, stairs up and
down, stepping onto and off a box, and a long stride over a gap.

The gait model, in the order it is built:

1. **Footstep plan.** Each clip is a list of footholds (side, x, y, yaw) with
   landing times. A step of period ``T`` swings the foot for ``swing_frac * T``:
   below 1 there is double support (walking), above 1 a flight phase (jogging).
   A foothold's height is the terrain under its whole footprint, which must be
   flat (a plan that puts a foot across an edge is an error).
2. **Stance.** A foot in stance sits exactly on its foothold: flat, still, its
   sole on the terrain.
3. **Swing.** Between footholds the ankle follows a minimum-jerk blend in x, y
   and yaw, and a vertical arc ``lerp(z0, z1) + c * 4 s (1 - s)`` whose height
   ``c`` is raised until the whole (pitched) footprint clears the terrain under
   it (stair nosings, box edges) by ``margin`` (never below ``clearance``). The
   foot pitches toe-down early in swing, as the shank folds (``swing_pitch *
   6.75 s (1 - s)^2``: zero at lift-off and touch-down, largest at s = 1/3).
4. **Pelvis.** Horizontal: the mid-point of the two feet, Gaussian-smoothed over
   about a step (constant-speed progress that anticipates the first step and
   settles after the last), plus a lateral sway toward the stance foot. Heading:
   the smoothed mean foot yaw. Height: terrain under the feet (smoothed) plus a
   nominal height, a vertical bob (highest in single support when walking,
   lowest in stance when jogging). Then ``place_pelvis`` moves it (along the
   heading and vertically, as little as possible) so that no leg is longer than
   ``reach * (thigh + shank)`` and every stance shank leans within the range a
   flat foot allows on the G1 ankle (forward 0.8, back 0.45 rad): without heel
   lift, a step down from a box has to lower the body over the rear foot first.
5. **Upper body.** Pelvis yaw oscillates with the legs, the trunk leans forward
   with speed and counter-rotates, the arms swing opposite to the legs with a
   bent elbow. Arms are built in the trunk frame from segment lengths.

The result is a ``KeypointClip`` at ``fps`` with the exact terrain and the foot
rest heights, so the retargeter's contact detection sees the true footholds.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.ndimage import gaussian_filter1d

from stages.motion_retarget.keypoints import KEYPOINTS, KP, Box, Ground, KeypointClip

KINDS: tuple[str, ...] = ("stand", "walk", "walk_turn", "jog", "stairs_up", "stairs_down", "box", "gap")
"""Procedural motion types."""


@dataclass(frozen=True)
class HumanBody:
    """Segment lengths (m) of the synthetic human, an adult of about 1.75 m."""

    hip_half_width: float = 0.09
    """Hip joint centre to the pelvis mid-line."""
    thigh: float = 0.44
    """Hip to knee."""
    shank: float = 0.43
    """Knee to ankle."""
    ankle_height: float = 0.08
    """Ankle centre above the sole, foot flat."""
    toe_forward: float = 0.14
    """Ankle to toe joint (ball of the foot), along the foot."""
    toe_height: float = 0.025
    """Toe joint above the sole."""
    heel_back: float = 0.06
    """Footprint behind the ankle."""
    tip_forward: float = 0.20
    """Footprint ahead of the ankle (toe tip)."""
    foot_half_width: float = 0.05
    """Half the footprint width."""
    torso_height: float = 0.30
    """Hip centre to the chest keypoint, along the trunk."""
    shoulder_height: float = 0.47
    """Hip centre to the shoulder line, along the trunk."""
    shoulder_half_width: float = 0.18
    """Shoulder joint to the trunk mid-line."""
    head_height: float = 0.64
    """Hip centre to the head keypoint (skull base), along the trunk."""
    upper_arm: float = 0.29
    """Shoulder to elbow."""
    forearm: float = 0.26
    """Elbow to wrist."""
    hand: float = 0.09
    """Wrist to the hand keypoint (mid palm)."""

    @property
    def leg(self) -> float:
        """Hip to ankle with the knee straight."""
        return self.thigh + self.shank


@dataclass(frozen=True)
class Gait:
    """Timing and style of one gait."""

    period: float
    """Step period T (s): time between successive footfalls."""
    swing_frac: float
    """Swing time / T: < 1 gives double support, > 1 a flight phase."""
    height: float
    """Nominal hip-centre height above the terrain (m)."""
    bob: float
    """Peak-to-peak vertical pelvis oscillation (m)."""
    bob_sign: float
    """+1: highest in single support (walking); -1: lowest in stance (running)."""
    sway: float
    """Lateral pelvis shift toward the stance foot (m)."""
    lean: float
    """Forward trunk lean (rad)."""
    arm_swing: float
    """Shoulder flexion amplitude (rad), opposite to the same-side leg."""
    elbow: float
    """Mean elbow flexion (rad)."""
    clearance: float
    """Least swing apex height above the straight line (m)."""
    pelvis_yaw: float = 0.05
    """Pelvis rotation amplitude (rad), with the forward leg."""
    trunk_yaw: float = 0.04
    """Thorax counter-rotation amplitude (rad), against the pelvis."""
    swing_pitch: float = 0.35
    """Largest toe-down foot pitch, early in swing (rad): the foot follows the folding shank."""
    pelvis_roll: float = 0.05
    """Pelvic obliquity amplitude (rad): the swing-side hip drops."""
    pelvis_tilt: float = 0.025
    """Pelvic tilt amplitude (rad), twice per stride."""
    trunk_pitch: float = 0.02
    """Thorax flexion-extension amplitude (rad), twice per stride, against the pelvic tilt."""
    trunk_roll: float = 0.015
    """Thorax lateral lean amplitude (rad) toward the stance side (it stays nearly upright)."""
    elbow_swing: float = 0.12
    """Elbow flexion amplitude (rad), flexing as the shoulder flexes."""
    arm_abduction: float = 0.12
    """Mean shoulder abduction (rad)."""
    abduction_swing: float = 0.03
    """Shoulder abduction amplitude (rad), more abduction on the backswing."""
    wrist_swing: float = 0.07
    """Wrist flexion amplitude (rad): the hand trails the forearm's swing."""
    forearm_roll: float = 0.06
    """Forearm pronation amplitude (rad) with the swing, about a neutral, thumb-forward hand."""


# Upper-body amplitudes, human walking (the retargeter then maps them onto the G1):
# - shoulder flexion-extension ~24 deg total at free speed (~1.3 m/s), ~33 deg fast; elbow
#   ~20 deg total about ~25 deg mean flexion, in phase with the shoulder (Murray, Sepic and
#   Barnard 1967, "Patterns of sagittal rotation of the upper limbs in walking", Phys. Ther.
#   47:272); arm swing grows about linearly with speed (Meyns, Bruijn and Duysens 2013, "The
#   how and why of arm swing during human walking", Gait Posture 38:555);
# - pelvis: rotation +-4-5 deg, obliquity +-4 deg (the swing side drops), tilt +-2 deg twice per
#   stride (Perry and Burnfield 2010, "Gait Analysis: Normal and Pathological Function", 2nd ed.);
# - thorax: counter-rotation against the pelvis growing with speed (~+-3-6 deg; Bruijn et al. 2008,
#   "Coordination of leg swing, thorax rotations, and pelvis rotations during gait", Gait Posture
#   27:455), lateral flexion ~7 deg and flexion-extension ~2-4 deg total, twice per stride
#   (Thorstensson et al. 1984, "Trunk movements in human locomotion", Acta Physiol. Scand. 121:9).
# Not from a reference (none reviewed gives them): shoulder abduction +-2 deg about 7 deg, a hand
# that trails the forearm by +-4 deg of wrist flexion and +-3.5 deg of forearm pronation.


def walk_gait(speed: float, body: HumanBody = HumanBody()) -> tuple[Gait, float]:
    """Walking gait and step length at ``speed`` m/s: cadence 1.4 + 0.6 v steps/s.

    A little faster than adult data (1.2 + 0.5 v) because the feet stay flat: without heel strike
    and toe-off a long step would force a deep pelvis dip."""
    cadence = 1.4 + 0.6 * speed
    v = speed
    gait = Gait(period=1.0 / cadence, swing_frac=0.78, height=body.ankle_height + 0.955 * body.leg,
                bob=0.015 + 0.02 * v, bob_sign=1.0, sway=0.03 - 0.008 * v, lean=0.03 + 0.03 * v,
                arm_swing=0.05 + 0.12 * v, elbow=0.3 + 0.1 * v, clearance=0.05,
                pelvis_yaw=0.03 + 0.03 * v, trunk_yaw=0.02 + 0.03 * v, pelvis_roll=0.04 + 0.02 * v,
                pelvis_tilt=0.015 + 0.01 * v, trunk_pitch=0.01 + 0.01 * v, trunk_roll=0.01 + 0.005 * v,
                elbow_swing=0.06 + 0.08 * v, abduction_swing=0.02 + 0.01 * v, wrist_swing=0.04 + 0.03 * v,
                forearm_roll=0.03 + 0.03 * v)
    return gait, speed / cadence


def jog_gait(speed: float, body: HumanBody = HumanBody()) -> tuple[Gait, float]:
    """Jogging gait and step length at ``speed`` m/s: cadence 2.4 + 0.15 v steps/s, flight phases."""
    cadence = 2.4 + 0.15 * speed
    gait = Gait(period=1.0 / cadence, swing_frac=1.3, height=body.ankle_height + 0.94 * body.leg,
                bob=0.05, bob_sign=-1.0, sway=0.01, lean=0.12, arm_swing=0.45, elbow=1.35, clearance=0.09,
                pelvis_yaw=0.09, trunk_yaw=0.09, swing_pitch=0.7, pelvis_roll=0.06, pelvis_tilt=0.03,
                trunk_pitch=0.03, trunk_roll=0.02, elbow_swing=0.2, arm_abduction=0.2, abduction_swing=0.04,
                wrist_swing=0.1, forearm_roll=0.08)
    return gait, speed / cadence


@dataclass(frozen=True)
class Foothold:
    """One stance of one foot."""

    side: int
    """0 left, 1 right."""
    t_on: float
    """Landing time (s)."""
    t_off: float
    """Lift-off time (s)."""
    x: float
    """Ankle x (m)."""
    y: float
    """Ankle y (m)."""
    yaw: float
    """Foot heading (rad)."""
    z: float
    """Terrain height under the footprint (m)."""


@dataclass(frozen=True)
class Step:
    """A planned step: move ``side`` to (x, y, yaw), landing ``period`` s after the previous footfall."""

    side: int
    """0 left, 1 right."""
    x: float
    """Target ankle x (m)."""
    y: float
    """Target ankle y (m)."""
    yaw: float
    """Target heading (rad)."""
    period: float
    """Time from the previous footfall to this one (s)."""
    swing: float
    """Swing duration (s)."""


def _foothold_height(ground: Ground, body: HumanBody, x: float, y: float, yaw: float, what: str) -> float:
    """Terrain height under a footprint; raises if the footprint is not on one flat patch."""
    args = (np.array([x]), np.array([y]), np.array([yaw]), body.heel_back, body.tip_forward, body.foot_half_width)
    hi = float(ground.max_under(*args)[0])
    lo = -float(Ground(-ground.base, tuple(Box(b.x0, b.x1, b.y0, b.y1, -b.top) for b in ground.boxes))
                .max_under(*args)[0])
    if hi - lo > 1e-9:
        raise ValueError(f"procedural plan: {what} at ({x:.3f}, {y:.3f}) straddles a terrain edge "
                         f"({lo:.3f} .. {hi:.3f} m)")
    return hi


def plan_footholds(start: tuple[tuple[float, float, float], tuple[float, float, float]], steps: list[Step],
                   t_start: float, t_tail: float, ground: Ground, body: HumanBody
                   ) -> tuple[list[list[Foothold]], float]:
    """Footholds per side from a start stance and a step list; returns (footholds[2], clip duration)."""
    holds: list[list[Foothold]] = [[], []]
    cur = [list(start[0]) + [0.0], list(start[1]) + [0.0]]  # x, y, yaw, t_on
    t = t_start
    last_land = [0.0, 0.0]
    for k, st in enumerate(steps):
        t += st.period
        lift = t - st.swing
        if lift <= last_land[st.side] + 1e-6:
            raise ValueError(f"procedural plan: step {k} lifts the {'LR'[st.side]} foot at {lift:.2f} s, "
                             f"before it landed ({last_land[st.side]:.2f} s)")
        x, y, yaw, t_on = cur[st.side]
        holds[st.side].append(Foothold(st.side, t_on, lift, x, y, yaw,
                                       _foothold_height(ground, body, x, y, yaw, f"step {k} start")))
        cur[st.side] = [st.x, st.y, st.yaw, t]
        last_land[st.side] = t
    t_end = t + t_tail
    for side in (0, 1):
        x, y, yaw, t_on = cur[side]
        holds[side].append(Foothold(side, t_on, t_end + 1.0, x, y, yaw,
                                    _foothold_height(ground, body, x, y, yaw, "final stance")))
    return holds, t_end


def _min_jerk(s: np.ndarray) -> np.ndarray:
    return s ** 3 * (10 - 15 * s + 6 * s ** 2)


def swing_floor(ground: Ground, body: HumanBody, x: np.ndarray, y: np.ndarray, yaw: np.ndarray,
                pitch: np.ndarray, margin: float) -> np.ndarray:
    """Lowest ankle height [n] that keeps a pitched footprint ``margin`` above the terrain."""
    need = np.full(x.shape, -np.inf)
    c, s = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    for u in np.linspace(-body.heel_back - margin, body.tip_forward + margin, 7):
        for lat in (-body.foot_half_width, 0.0, body.foot_half_width):
            px = x + c * u * cp - s * lat
            py = y + s * u * cp + c * lat
            z_rel = -body.ankle_height * cp - u * sp   # point below the ankle, pitch > 0 = toe down
            need = np.maximum(need, ground.height_at(px, py) + margin - z_rel)
    return need


def foot_trajectories(holds: list[list[Foothold]], t: np.ndarray, ground: Ground, body: HumanBody,
                      clearance: float, swing_pitch: float, margin: float = 0.02
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ankle [T, 2, 3], foot yaw [T, 2], foot pitch [T, 2], contact [T, 2] bool, reference ground [T, 2]."""
    n = len(t)
    ankle = np.zeros((n, 2, 3))
    yaw = np.zeros((n, 2))
    pitch = np.zeros((n, 2))
    contact = np.zeros((n, 2), dtype=bool)
    gref = np.zeros((n, 2))
    for side in (0, 1):
        hs = holds[side]
        for i, h in enumerate(hs):
            m = (t >= h.t_on) & (t <= h.t_off) if i else (t <= h.t_off)
            ankle[m, side] = (h.x, h.y, h.z + body.ankle_height)
            yaw[m, side] = h.yaw
            contact[m, side] = True
            gref[m, side] = h.z
            if i + 1 == len(hs):
                break
            nxt = hs[i + 1]
            m = (t > h.t_off) & (t < nxt.t_on)
            if not m.any():
                continue
            s = (t[m] - h.t_off) / (nxt.t_on - h.t_off)
            b = _min_jerk(s)
            dyaw = np.angle(np.exp(1j * (nxt.yaw - h.yaw)))
            x = h.x + (nxt.x - h.x) * b
            y = h.y + (nxt.y - h.y) * b
            fy = h.yaw + dyaw * b
            fp = swing_pitch * 6.75 * s * (1 - s) ** 2        # peaks at s = 1/3, flat at both ends
            z0, z1 = h.z + body.ankle_height, nxt.z + body.ankle_height
            base = z0 + (z1 - z0) * b
            bump = 4 * s * (1 - s)
            obst = swing_floor(ground, body, x, y, fy, fp, margin)
            need = np.where(bump > 0.05, (obst - base) / np.maximum(bump, 1e-9), 0.0)
            c = max(clearance, float(need.max()))
            z = np.maximum(base + c * bump, obst - margin)   # the max only acts at the very ends
            ankle[m, side] = np.stack([x, y, z], axis=-1)
            yaw[m, side] = fy
            pitch[m, side] = fp
            gref[m, side] = h.z + (nxt.z - h.z) * b
    return ankle, yaw, pitch, contact, gref


SHANK_TILT_FORWARD = 0.8
"""Largest forward lean of a stance shank over its flat foot (rad); the G1 ankle allows 0.87."""
SHANK_TILT_BACK = 0.45
"""Largest backward lean of a stance shank (rad); the G1 ankle allows 0.52."""


def _leg_violation(pelvis: np.ndarray, hip_off: np.ndarray, ankle: np.ndarray, foot_fwd: np.ndarray,
                   stance: np.ndarray, body: HumanBody, reach: float) -> np.ndarray:
    """Constraint violation [T, C] of candidate pelvis positions [T, C, 3] for one leg."""
    hip = pelvis + hip_off[:, None, :]
    a = ankle[:, None, :] - hip
    d = np.linalg.norm(a, axis=-1)
    viol = np.maximum(0.0, d - reach * body.leg)
    u = a / np.maximum(d, 1e-9)[..., None]
    dd = np.clip(d, 1e-6, body.leg * 0.9999)
    cos_h = np.clip((body.thigh ** 2 + dd ** 2 - body.shank ** 2) / (2 * body.thigh * dd), -1.0, 1.0)
    sin_h = np.sqrt(1.0 - cos_h ** 2)
    f = foot_fwd[:, None, :]
    perp = f - (f * u).sum(-1, keepdims=True) * u
    perp /= np.maximum(np.linalg.norm(perp, axis=-1, keepdims=True), 1e-9)
    knee = hip + body.thigh * (cos_h[..., None] * u + sin_h[..., None] * perp)
    sh = knee - ankle[:, None, :]
    tilt = np.arctan2((sh * f).sum(-1), sh[..., 2])
    tilt_viol = np.maximum(0.0, tilt - SHANK_TILT_FORWARD) + np.maximum(0.0, -SHANK_TILT_BACK - tilt)
    # Tilt (rad) is weighed as metres at about a shank length, comparable with the reach excess.
    return viol + np.where(stance[:, None], tilt_viol * 0.3, 0.0)


def place_pelvis(nominal: np.ndarray, fwd: np.ndarray, hip_off: np.ndarray, ankle: np.ndarray,
                 foot_yaw: np.ndarray, contact: np.ndarray, body: HumanBody, fps: float,
                 reach: float = 0.985) -> np.ndarray:
    """Move the nominal pelvis [T, 3] (along the heading and vertically) as little as possible so that no
    leg is longer than ``reach * leg`` and every stance shank leans within the flat-foot ankle range.

    A grid search per frame (vectorised): candidates with the least violation win, ties go to the
    smallest move (vertical moves cost half as much as horizontal ones); the result is smoothed.
    """
    feet = []
    for side in (0, 1):
        ff = np.stack([np.cos(foot_yaw[:, side]), np.sin(foot_yaw[:, side]), np.zeros(len(nominal))], -1)
        feet.append((side, 1.0 if side == 0 else -1.0, ff))

    def violation(cand: np.ndarray, sel: np.ndarray) -> np.ndarray:
        v = np.zeros(cand.shape[:2])
        for side, sgn, ff in feet:
            v += _leg_violation(cand, sgn * hip_off[sel], ankle[sel, side], ff[sel], contact[sel, side], body, reach)
        return v

    chosen = np.zeros_like(nominal)
    everywhere = np.ones(len(nominal), dtype=bool)
    bad = violation(nominal[:, None, :], everywhere)[:, 0] > 1e-9
    if bad.any():  # search only where the nominal pelvis breaks a constraint (zero move is best elsewhere)
        dx = np.linspace(-0.3, 0.3, 25)
        dz = np.linspace(-0.3, 0.06, 37)
        DX, DZ = (g.reshape(-1) for g in np.meshgrid(dx, dz))
        off = np.zeros((int(bad.sum()), len(DX), 3))
        off[..., :2] = DX[None, :, None] * fwd[bad][:, None, :]
        off[..., 2] = DZ[None, :]
        viol = violation(nominal[bad][:, None, :] + off, bad)
        cost = DX ** 2 + 0.5 * DZ ** 2
        best = np.argmin(np.round(viol, 4) * 1e3 + cost[None, :], axis=1)
        chosen[bad] = off[np.arange(len(best)), best]
    return nominal + _smooth(chosen, 0.06, fps)


def _smooth(x: np.ndarray, sigma_s: float, fps: float) -> np.ndarray:
    if sigma_s <= 0:
        return x
    return gaussian_filter1d(x, sigma_s * fps, axis=0, mode="nearest")


def _rz(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.moveaxis(np.array([[c, -s, z], [s, c, z], [z, z, o]]), (0, 1), (-2, -1))


def _ry(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.moveaxis(np.array([[c, z, s], [z, o, z], [-s, z, c]]), (0, 1), (-2, -1))


def _rx(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.moveaxis(np.array([[o, z, z], [z, c, -s], [z, s, c]]), (0, 1), (-2, -1))


def synthesize(name: str, kind: str, holds: list[list[Foothold]], duration: float, gait: Gait, ground: Ground,
               fps: float, body: HumanBody = HumanBody(), step_length: float = 0.5, reach: float = 0.985,
               idle: bool = False) -> KeypointClip:
    """Whole-body keypoints from a foothold plan (steps 2-5 of the module docstring)."""
    t = np.arange(int(round(duration * fps)) + 1) / fps
    ankle, fyaw, fpitch, contact, gref = foot_trajectories(holds, t, ground, body, gait.clearance, gait.swing_pitch)
    n = len(t)
    T = gait.period

    # Pelvis horizontal path and heading.
    mid = 0.5 * (ankle[:, 0, :2] + ankle[:, 1, :2])
    pxy = _smooth(mid, 0.45 * T, fps)
    heading = _smooth(np.unwrap(fyaw[:, 0]) * 0.5 + np.unwrap(fyaw[:, 1]) * 0.5, 0.5 * T, fps)
    fwd = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    left = np.stack([-np.sin(heading), np.cos(heading)], axis=-1)
    single = contact[:, 0] ^ contact[:, 1]
    stance_side = np.where(contact[:, 0] & ~contact[:, 1], 1.0, np.where(contact[:, 1] & ~contact[:, 0], -1.0, 0.0))
    sway = _smooth(stance_side, 0.2 * T, fps) * gait.sway
    if idle:  # standing: slow weight shifts instead of stepping sway
        sway = gait.sway * np.sin(2 * np.pi * t / 5.0)
    pxy = pxy + left * sway[:, None]

    # Pelvis height: terrain reference + nominal + bob (place_pelvis then enforces reach and
    # ankle range). The bob follows
    # single support (walking: highest there) or flight (running: highest there), made
    # zero-mean over the stepping part of the clip so standing ends keep the nominal height.
    ground_ref = _smooth(gref.mean(axis=1), 0.35 * T, fps)
    lifts = [h.t_off for hs in holds for h in hs[:-1]]
    lands = [h.t_on for hs in holds for h in hs[1:]]
    walking = np.zeros(n)
    if lifts:
        walking = ((t >= min(lifts)) & (t <= max(lands))).astype(float)
    signal = single if gait.bob_sign > 0 else ~(contact[:, 0] | contact[:, 1])
    signal = _smooth(signal.astype(float), 0.12 * T, fps)
    mean = float(signal[walking > 0].mean()) if walking.any() else 0.0
    bob = gait.bob * (signal - mean * _smooth(walking, 0.3 * T, fps))
    if idle:
        bob = 0.012 * np.sin(2 * np.pi * t / 3.1)
    z_nom = ground_ref + gait.height + bob

    # Yaw offsets and the leg-phase signal (left foot ahead -> +1).
    rel = ((ankle[:, 0, :2] - ankle[:, 1, :2]) * fwd).sum(-1)
    phase = np.clip(_smooth(rel, 0.05 * T, fps) / max(step_length, 0.2), -1.0, 1.0)
    # Twice-per-stride signal: +1 in double support (a foot far ahead), -1 at mid-stance.
    double = 2.0 * phase ** 2 - 1.0
    side_s = _smooth(stance_side, 0.2 * T, fps)
    still = 0.0 if idle else 1.0
    pelvis_yaw = heading - gait.pelvis_yaw * phase
    pelvis_roll = gait.pelvis_roll * side_s * still            # + roll: the right (swing) hip drops
    pelvis_tilt = gait.pelvis_tilt * double * still
    if idle:  # standing: slow, small pelvis motions
        pelvis_roll = 0.02 * np.sin(2 * np.pi * t / 5.0)
        pelvis_tilt = 0.02 * np.sin(2 * np.pi * t / 6.1)
    R_pelvis = _rz(pelvis_yaw) @ _rx(pelvis_roll) @ _ry(pelvis_tilt)
    hip_off = np.einsum("tij,j->ti", R_pelvis, [0.0, body.hip_half_width, 0.0])

    nominal = np.concatenate([pxy, z_nom[:, None]], axis=-1)
    pelvis = place_pelvis(nominal, fwd, hip_off, ankle, fyaw, contact, body, fps, reach=reach)

    # Trunk, head and arms: the thorax counter-rotates against the pelvis, flexes against its
    # tilt and stays nearly upright while the pelvis rolls (the waist takes the difference).
    trunk_yaw = heading + gait.trunk_yaw * phase
    trunk_pitch = gait.lean - gait.trunk_pitch * double * still
    trunk_roll = -gait.trunk_roll * side_s * still
    if idle:
        trunk_yaw = heading + 0.05 * np.sin(2 * np.pi * t / 4.3)
        trunk_pitch = gait.lean + 0.025 * np.sin(2 * np.pi * t / 3.3)
        trunk_roll = 0.015 * np.sin(2 * np.pi * t / 4.7)
    R_trunk = _rz(trunk_yaw) @ _ry(trunk_pitch) @ _rx(trunk_roll)

    def trunk_point(v: tuple[float, float, float]) -> np.ndarray:
        return pelvis + np.einsum("tij,j->ti", R_trunk, np.asarray(v))

    pos = np.full((n, len(KEYPOINTS), 3), np.nan)
    pos[:, KP["pelvis"]] = pelvis
    pos[:, KP["left_hip"]] = pelvis + hip_off
    pos[:, KP["right_hip"]] = pelvis - hip_off
    pos[:, KP["torso"]] = trunk_point((0.0, 0.0, body.torso_height))
    pos[:, KP["head"]] = trunk_point((0.03, 0.0, body.head_height))
    arm_phase = phase if not idle else 0.3 * np.sin(2 * np.pi * t / 3.7)
    rate = np.gradient(_smooth(arm_phase, 0.05 * T, fps)) * fps
    swing_rate = np.clip(rate / max(float(np.percentile(np.abs(rate), 95)), 1e-6), -1.5, 1.5)  # ~[-1, 1]
    rotations = {"pelvis": R_pelvis, "torso": R_trunk}
    for side, sgn, prefix in ((0, 1.0, "left"), (1, -1.0, "right")):
        foot_rot = _rz(fyaw[:, side])
        pos[:, KP[f"{prefix}_ankle"]] = ankle[:, side]
        pos[:, KP[f"{prefix}_toe"]] = ankle[:, side] + np.einsum(
            "tij,j->ti", foot_rot @ _ry(fpitch[:, side]), [body.toe_forward, 0.0, body.toe_height - body.ankle_height])
        # Knee from two-link IK in the leg plane, bending forward along the foot heading.
        hip = pos[:, KP[f"{prefix}_hip"]]
        a = ankle[:, side] - hip
        d = np.clip(np.linalg.norm(a, axis=-1), 1e-6, body.leg * 0.9999)
        u = a / d[:, None]
        cos_h = (body.thigh ** 2 + d ** 2 - body.shank ** 2) / (2 * body.thigh * d)
        sin_h = np.sqrt(np.clip(1 - cos_h ** 2, 0, 1))
        fdir = np.einsum("tij,j->ti", foot_rot, [1.0, 0.0, 0.0])
        perp = fdir - (fdir * u).sum(-1, keepdims=True) * u
        perp /= np.linalg.norm(perp, axis=-1, keepdims=True)
        pos[:, KP[f"{prefix}_knee"]] = hip + body.thigh * (cos_h[:, None] * u + sin_h[:, None] * perp)
        # Arm: swing opposite to the same-side leg; the elbow flexes with the shoulder; a little
        # more abduction on the backswing; the hand trails the swing (wrist flexion, pronation).
        swing = -sgn * arm_phase                                 # +1: this arm fully forward
        flex = gait.arm_swing * swing + 0.05
        elbow_f = gait.elbow + gait.elbow_swing * swing
        abd = sgn * (gait.arm_abduction - gait.abduction_swing * swing)
        wrist_f = -gait.wrist_swing * (-sgn * swing_rate)      # lags: extends while the arm swings forward
        pron = sgn * gait.forearm_roll * swing
        shoulder = trunk_point((0.0, sgn * body.shoulder_half_width, body.shoulder_height))
        R_arm = R_trunk @ _rx(abd)
        down = np.array([0.0, 0.0, -1.0])
        upper = np.einsum("tij,j->ti", R_arm @ _ry(-flex), down)
        lower = np.einsum("tij,j->ti", R_arm @ _ry(-(flex + elbow_f)), down)
        elbow = shoulder + body.upper_arm * upper
        wrist = elbow + body.forearm * lower
        # Hand frame in the G1 convention (x along the hand, identity with the forearm pointing
        # forward, thumb up: the G1 wrist's zero pose), flexed at the wrist, rolled about x.
        R_hand = R_arm @ _ry(-(flex + elbow_f + wrist_f)) @ _ry(np.full(n, np.pi / 2)) @ _rx(pron)
        pos[:, KP[f"{prefix}_shoulder"]] = shoulder
        pos[:, KP[f"{prefix}_elbow"]] = elbow
        pos[:, KP[f"{prefix}_wrist"]] = wrist
        pos[:, KP[f"{prefix}_hand"]] = wrist + body.hand * R_hand[:, :, 0]
        rotations[f"{prefix}_wrist"] = R_hand
    present = np.ones(len(KEYPOINTS), dtype=bool)
    return KeypointClip(name=name, kind=kind, source=f"procedural:{name}", fps=fps, positions=pos, present=present,
                        rotations=rotations, ground=ground,
                        foot_rest_height={"ankle": body.ankle_height, "toe": body.toe_height})


# ----------------------------------------------------------------------------- clip builders

def _straight_steps(x0: float, xs: list[float], w: float, gait: Gait, first_side: int = 1) -> list[Step]:
    """Alternating steps landing at ankle x positions ``xs`` (feet at y = +-w), heading +x."""
    out = []
    side = first_side
    for x in xs:
        out.append(Step(side, x, w if side == 0 else -w, 0.0, gait.period, gait.swing_frac * gait.period))
        side = 1 - side
    return out


def _close_feet(steps: list[Step], gait: Gait, w: float) -> list[Step]:
    """Append the step that brings the trailing foot beside the leading one."""
    last = steps[-1]
    side = 1 - last.side
    y = w if side == 0 else -w
    return steps + [Step(side, last.x, y, last.yaw, gait.period, gait.swing_frac * gait.period)]


def stand_clip(duration: float, fps: float, body: HumanBody = HumanBody()) -> KeypointClip:
    """Standing with slow weight shifts, small trunk and arm motion; feet never move."""
    gait, _ = walk_gait(0.0, body)
    gait = replace(gait, sway=0.035, height=body.ankle_height + 0.97 * body.leg, arm_swing=0.15, elbow=0.35)
    w = body.hip_half_width
    ground = Ground()
    holds, t_end = plan_footholds(((0.0, w, 0.0), (0.0, -w, 0.0)), [], 0.0, duration, ground, body)
    return synthesize("stand", "stand", holds, t_end, gait, ground, fps, body, idle=True)


def walk_clip(speed: float, duration: float, fps: float, turn_rate: float = 0.0,
              body: HumanBody = HumanBody()) -> KeypointClip:
    """Walking at ``speed`` m/s for about ``duration`` s, along a straight line or an arc (``turn_rate`` rad/s)."""
    gait, L = walk_gait(speed, body)
    w = body.hip_half_width
    lead_in, tail = 0.6, 0.8
    n_steps = max(2, int((duration - lead_in - tail) / gait.period) - 1)
    kappa = turn_rate / speed if speed > 0 else 0.0
    steps = []
    side = 1
    for k in range(1, n_steps + 1):
        s = k * L
        psi = kappa * s
        if abs(kappa) > 1e-9:
            cx, cy = np.sin(psi) / kappa, (1 - np.cos(psi)) / kappa
        else:
            cx, cy = s, 0.0
        lat = w if side == 0 else -w
        steps.append(Step(side, cx - np.sin(psi) * lat, cy + np.cos(psi) * lat, psi, gait.period,
                          gait.swing_frac * gait.period))
        side = 1 - side
    last = steps[-1]
    psi = last.yaw
    # Closing step: trailing foot beside the leading one, 2w across the heading.
    sgn = 1.0 if last.side == 1 else -1.0  # leading foot right -> trailing (left) goes to +2w on the left
    steps.append(Step(1 - last.side, last.x - np.sin(psi) * 2 * w * sgn, last.y + np.cos(psi) * 2 * w * sgn, psi,
                      gait.period, gait.swing_frac * gait.period))
    ground = Ground()
    holds, t_end = plan_footholds(((0.0, w, 0.0), (0.0, -w, 0.0)), steps, lead_in, tail, ground, body)
    if turn_rate == 0:
        name = f"walk_{speed:.1f}"
    else:
        name = f"walk_turn_{'left' if turn_rate > 0 else 'right'}_{abs(turn_rate):.1f}"
    kind = "walk" if turn_rate == 0 else "walk_turn"
    return synthesize(name, kind, holds, t_end, gait, ground, fps, body, step_length=L)


def jog_clip(speed: float, duration: float, fps: float, body: HumanBody = HumanBody()) -> KeypointClip:
    """Jogging at ``speed`` m/s with flight phases, starting and ending with a short walk-in/stop."""
    gait, L = jog_gait(speed, body)
    w = body.hip_half_width * 0.8
    lead_in, tail = 0.6, 0.9
    n_steps = max(4, int((duration - lead_in - tail) / gait.period) - 2)
    # Accelerate over the first steps and decelerate over the last ones (step length ramps).
    ramp = np.minimum(1.0, np.minimum(np.arange(1, n_steps + 1), n_steps + 1 - np.arange(1, n_steps + 1)) / 3.0)
    xs = np.cumsum(L * (0.35 + 0.65 * ramp))
    steps = []
    for k, x in enumerate(xs):
        side = 1 if k % 2 == 0 else 0
        slow = 0.35 + 0.65 * ramp[k]
        swing = gait.period * (0.8 + (gait.swing_frac - 0.8) * slow)
        steps.append(Step(side, float(x), w if side == 0 else -w, 0.0, gait.period, swing))
    steps = _close_feet(steps, replace(gait, swing_frac=0.8), w)
    ground = Ground()
    holds, t_end = plan_footholds(((0.0, w, 0.0), (0.0, -w, 0.0)), steps, lead_in, tail, ground, body)
    return synthesize(f"jog_{speed:.1f}", "jog", holds, t_end, gait, ground, fps, body, step_length=L)


def _tread_center(x0: float, tread: float, body: HumanBody) -> float:
    """Ankle x that centres the footprint on a tread starting at ``x0``."""
    return x0 + (tread - body.heel_back - body.tip_forward) / 2 + body.heel_back


def stairs_clip(up: bool, n_stairs: int, rise: float, tread: float, fps: float,
                body: HumanBody = HumanBody()) -> KeypointClip:
    """Walking up (or down) ``n_stairs`` steps of ``rise`` x ``tread``, step over step, with flat run-in/out."""
    gait, L = walk_gait(0.7, body)
    gait = replace(gait, period=0.75, swing_frac=0.72, clearance=0.06, lean=0.1 if up else 0.02)
    w = body.hip_half_width
    L = min(L, 0.45)
    x_flat = [L * k for k in (1, 2)]
    x_s = x_flat[-1] - _tread_center(0.0, tread, body) + tread  # first tread centre one tread past the last flat step
    boxes = []
    for j in range(n_stairs):
        h = (j + 1) * rise if up else (n_stairs - 1 - j) * rise
        boxes.append(Box(x_s + j * tread, x_s + (j + 1) * tread, -5.0, 5.0, h))
    top = n_stairs * rise
    if up:
        boxes.append(Box(x_s + n_stairs * tread, 1e3, -5.0, 5.0, top))
        ground = Ground(0.0, tuple(boxes))
    else:
        ground = Ground(0.0, (Box(-1e3, x_s, -5.0, 5.0, top), *boxes[:-1]))
    xs = x_flat + [_tread_center(x_s + j * tread, tread, body) for j in range(n_stairs)]
    x_end = x_s + n_stairs * tread
    xs += [x_end + body.heel_back + 0.08, x_end + body.heel_back + 0.08 + L]
    steps = _close_feet(_straight_steps(0.0, xs, w, gait), gait, w)
    holds, t_end = plan_footholds(((0.0, w, 0.0), (0.0, -w, 0.0)), steps, 0.6, 0.9, ground, body)
    name = f"stairs_{'up' if up else 'down'}"
    return synthesize(name, name, holds, t_end, gait, ground, fps, body, step_length=tread)


def box_clip(height: float, depth: float, fps: float, body: HumanBody = HumanBody()) -> KeypointClip:
    """Step up onto a box of ``height``, walk across its ``depth``, step down the far side, walk on."""
    gait, L = walk_gait(0.7, body)
    gait = replace(gait, period=0.8, swing_frac=0.72, clearance=0.07, lean=0.08)
    w = body.hip_half_width
    L = min(L, 0.45)
    x_flat = [L, 2 * L]
    x_b = x_flat[-1] + body.tip_forward + 0.12
    ground = Ground(0.0, (Box(x_b, x_b + depth, -5.0, 5.0, height),))
    # On the box: the last foothold right at the far edge, so the step down is short (the body
    # lowers over the rear foot, which stays flat); the first foothold below right at the base.
    x_d = x_b + depth
    first, last = x_b + body.heel_back + 0.08, x_d - body.tip_forward - 0.03
    n_on = max(2, int(np.ceil((last - first) / L)) + 1)
    on_box = list(np.linspace(first, last, n_on))
    xs = x_flat + on_box + [x_d + body.heel_back + 0.04, x_d + body.heel_back + 0.04 + L]
    steps = _close_feet(_straight_steps(0.0, xs, w, gait), gait, w)
    holds, t_end = plan_footholds(((0.0, w, 0.0), (0.0, -w, 0.0)), steps, 0.6, 0.9, ground, body)
    return synthesize("box_up_down", "box", holds, t_end, gait, ground, fps, body, step_length=L)


def gap_clip(width: float, depth: float, fps: float, body: HumanBody = HumanBody()) -> KeypointClip:
    """Walk to a gap of ``width``, cross it with one long stride, walk on."""
    gait, L = walk_gait(1.0, body)
    gait = replace(gait, clearance=0.07)
    w = body.hip_half_width
    x_flat = [L * k for k in (1, 2, 3)]
    x_g = x_flat[-1] + body.tip_forward + 0.05  # toe tip 5 cm before the near edge
    ground = Ground(0.0, (Box(x_g, x_g + width, -5.0, 5.0, -depth),))
    x_land = x_g + width + 0.05 + body.heel_back  # heel 5 cm past the far edge
    steps = _straight_steps(0.0, x_flat, w, gait)
    side = 1 - steps[-1].side
    long_period = gait.period * 1.35
    steps.append(Step(side, x_land, w if side == 0 else -w, 0.0, long_period, 0.85 * long_period))
    more = _straight_steps(0.0, [x_land + L * 0.8, x_land + L * 1.6], w, gait, first_side=1 - side)
    steps = _close_feet(steps + more, gait, w)
    holds, t_end = plan_footholds(((0.0, w, 0.0), (0.0, -w, 0.0)), steps, 0.6, 0.9, ground, body)
    return synthesize(f"gap_stride_{width:.2f}", "gap", holds, t_end, gait, ground, fps, body, step_length=L)
