"""The G1's left-right joint mirror as index-and-sign lists, without torch: the train config checks an
``env.action_joints`` set with it (configs validate without torch), ``symmetry.py`` builds its maps from it."""

from __future__ import annotations

import re

from shared.g1 import JOINT_NAMES

_NEGATED_JOINT = re.compile(r".*_(roll|yaw)_joint")


def joint_mirror() -> tuple[list[int], list[float]]:
    """(source index, sign) per joint: mirrored[j] = sign[j] * x[source[j]] over ``JOINT_NAMES``."""
    names = list(JOINT_NAMES)
    source, sign = [], []
    for name in names:
        other = ("right_" + name[5:] if name.startswith("left_") else
                 "left_" + name[6:] if name.startswith("right_") else name)
        if other not in names:
            raise ValueError(f"symmetry: joint {name!r} has no mirror {other!r} in the G1 joint list")
        source.append(names.index(other))
        sign.append(-1.0 if _NEGATED_JOINT.fullmatch(name) else 1.0)
    return source, sign


def action_mirror(driven: tuple[int, ...] | None = None) -> tuple[list[int], list[float]]:
    """(source, sign) over the action entries of the ``driven`` joints (JOINT_NAMES indices, sorted; None:
    all 29): the joint mirror restricted to them. The set must hold each joint's mirror (the 12 legs do)."""
    src, sgn = joint_mirror()
    if driven is None:
        return src, sgn
    pos = {j: k for k, j in enumerate(driven)}
    lone = [JOINT_NAMES[j] for j in driven if src[j] not in pos]
    if lone:
        raise ValueError(f"symmetry: env.action_joints drives {lone} without their mirrored joints")
    return [pos[src[j]] for j in driven], [sgn[j] for j in driven]
