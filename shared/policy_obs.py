"""The policy observation o_t (paper Eq. 1) and its scales/noise: shared by
train (the env builds it) and deploy (the robot PC rebuilds it from LowState).

o_t = [base ang vel 3, projected gravity 3, velocity command 3,
       joint pos 29 (relative to default), joint vel 29, last action 29]   (96)

With the gait clock on (``env.gait.clock``, off by default) o_t gains one more term at its end,
gait_phase = (sin 2 pi phi, cos 2 pi phi) of the gait cycle phi in [0, 1) (98): the recipe of
unitree_rl_gym's G1, where the clock gives the policy a stepping schedule to follow.
"""

from __future__ import annotations

NUM_JOINTS = 29
HISTORY = 8
"""Frames in the policy history o_{t-7..t}, oldest first."""

LAYOUT: tuple[tuple[str, int], ...] = (
    ("base_ang_vel", 3),
    ("projected_gravity", 3),
    ("velocity_command", 3),
    ("joint_pos", NUM_JOINTS),
    ("joint_vel", NUM_JOINTS),
    ("last_action", NUM_JOINTS),
)
"""(name, width) of each slice of o_t, in order."""

OBS_DIM = sum(w for _, w in LAYOUT)
"""96."""

GAIT_PHASE: tuple[str, int] = ("gait_phase", 2)
"""The gait clock term (sin, cos of the cycle phase), appended when the clock is on."""


def layout(gait_clock: bool = False) -> tuple[tuple[str, int], ...]:
    """(name, width) of each slice of o_t: the paper's ``LAYOUT``, plus ``GAIT_PHASE`` with the clock."""
    return LAYOUT + (GAIT_PHASE,) if gait_clock else LAYOUT


def obs_dim(gait_clock: bool = False) -> int:
    """Width of o_t: 96, or 98 with the gait clock."""
    return sum(w for _, w in layout(gait_clock))

SCALES: dict[str, float] = {"base_ang_vel": 0.25, "projected_gravity": 1.0, "velocity_command": 1.0,
                            "joint_pos": 1.0, "joint_vel": 0.05, "last_action": 1.0, "gait_phase": 1.0}
"""Multiplier applied to each part (FACTS §2)."""

NOISE: dict[str, float] = {"base_ang_vel": 0.2, "projected_gravity": 0.05, "velocity_command": 0.0,
                           "joint_pos": 0.01, "joint_vel": 0.5, "last_action": 0.0, "gait_phase": 0.0}
"""Half-width of the uniform noise added to each part before scaling (FACTS §2)."""


NORM_FLOOR: dict[str, float] = {"base_ang_vel": 0.2, "projected_gravity": 0.05, "velocity_command": 0.2,
                                "joint_pos": 0.05, "joint_vel": 0.5, "last_action": 0.2,
                                "gait_phase": 0.2}
"""Least std (unscaled units: rad/s, 1, m/s or rad/s, rad, rad/s, 1) the policy's running normaliser
divides by. A feature that hardly varied in training (a command held at 0, a joint the reference
keeps still) must not be amplified ~100x when the robot's reading moves: the floors are about the
sensor noise (FACTS §2) or a typical small command, not the training spread."""


def normalizer_floor(gait_clock: bool = False) -> list[float]:
    """[96] (or [98] with the gait clock) ``NORM_FLOOR`` per feature of o_t, in the scaled units the
    normaliser sees."""
    out: list[float] = []
    for name, width in layout(gait_clock):
        out += [NORM_FLOOR[name] * SCALES[name]] * width
    return out


def slices(gait_clock: bool = False) -> dict[str, slice]:
    """name -> slice of o_t in ``layout(gait_clock)``."""
    out, start = {}, 0
    for name, width in layout(gait_clock):
        out[name] = slice(start, start + width)
        start += width
    return out


SLICES: dict[str, slice] = slices()
"""name -> slice of o_t."""
