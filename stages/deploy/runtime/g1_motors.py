"""The G1's SDK motor slots by joint name: the runtime's own table, checked against every bundle.

A bundle lists its joints in policy order with names; the runtime maps each name to its motor slot
here (never by position), so a policy trained in another joint order still drives the right motors.
Order = the G1 29-DoF URDF = unitree_sdk2 motor index (FACTS §1); tests check it against shared.g1.
"""

from __future__ import annotations

_LEG = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
_ARM = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll", "wrist_pitch", "wrist_yaw")

SDK_JOINT_ORDER: tuple[str, ...] = (
    *(f"left_{j}_joint" for j in _LEG), *(f"right_{j}_joint" for j in _LEG),
    "waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint",
    *(f"left_{j}_joint" for j in _ARM), *(f"right_{j}_joint" for j in _ARM),
)
"""Joint name of SDK motor slot 0..28."""
SDK_INDEX: dict[str, int] = {n: i for i, n in enumerate(SDK_JOINT_ORDER)}
"""Joint name -> SDK motor slot."""
MODE_MACHINE_G1_29DOF = 5
"""LowState.mode_machine of a 29-DoF G1 (the sim bridge reports it; the runtime copies whatever the robot sends)."""
MODE_PR = 0
"""LowCmd.mode_pr: ankles and waist commanded as pitch/roll joints (the URDF's, what the policy was trained on)."""
