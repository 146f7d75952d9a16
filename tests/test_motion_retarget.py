"""motion_retarget: BVH parsing, skeleton profiles, procedural gaits, Pinocchio IK round trip,
quality verdicts, outputs (Parquet, MCAP, PNG) and the standalone CLI."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

from shared.amp_state import AMP_DIM, JOINT_VEL_SCALE, SLICES, split
from shared.config import ConfigError, build
from shared.foxglove_mcap import McapRecorder, read_messages, read_metadata
from shared.g1 import DEFAULT_JOINT_POS, JOINT_LOWER, JOINT_NAMES, JOINT_UPPER
from shared.pipeline.context import StageContext
from stages.motion_retarget import procedural as proc
from stages.motion_retarget.__main__ import main as cli_main
from stages.motion_retarget.bvh import BvhError, parse_bvh
from stages.motion_retarget.config import RetargetConfig
from stages.motion_retarget.g1_sites import default_q, g1_kinematics, site_positions, site_rotations
from stages.motion_retarget.keypoints import KEYPOINTS, KP, ORIENTED_KEYPOINTS, Ground, KeypointClip
from stages.motion_retarget.retarget import retarget_clip
from stages.motion_retarget.skeletons import SkeletonError, keypoints_from_bvh, load_profile
from stages.motion_retarget.stage import run

# ----------------------------------------------------------------------------- BVH generation

# (name, parent, offset in metres, Y up, facing +z); None parent = root. "*_End" = End Site.
LAFAN1 = [
    ("Hips", None, (0, 0.95, 0)),
    ("LeftUpLeg", "Hips", (0.09, -0.03, 0)), ("LeftLeg", "LeftUpLeg", (0, -0.43, 0)),
    ("LeftFoot", "LeftLeg", (0, -0.43, 0)), ("LeftToe", "LeftFoot", (0, -0.06, 0.13)),
    ("LeftToe_End", "LeftToe", (0, 0, 0.05)),
    ("RightUpLeg", "Hips", (-0.09, -0.03, 0)), ("RightLeg", "RightUpLeg", (0, -0.43, 0)),
    ("RightFoot", "RightLeg", (0, -0.43, 0)), ("RightToe", "RightFoot", (0, -0.06, 0.13)),
    ("RightToe_End", "RightToe", (0, 0, 0.05)),
    ("Spine", "Hips", (0, 0.1, 0)), ("Spine1", "Spine", (0, 0.1, 0)), ("Spine2", "Spine1", (0, 0.1, 0)),
    ("Neck", "Spine2", (0, 0.18, 0)), ("Head", "Neck", (0, 0.1, 0)), ("Head_End", "Head", (0, 0.15, 0)),
    ("LeftShoulder", "Spine2", (0.04, 0.14, 0)), ("LeftArm", "LeftShoulder", (0.14, 0, 0)),
    ("LeftForeArm", "LeftArm", (0.28, 0, 0)), ("LeftHand", "LeftForeArm", (0.25, 0, 0)),
    ("LeftHand_End", "LeftHand", (0.09, 0, 0)),
    ("RightShoulder", "Spine2", (-0.04, 0.14, 0)), ("RightArm", "RightShoulder", (-0.14, 0, 0)),
    ("RightForeArm", "RightArm", (-0.28, 0, 0)), ("RightHand", "RightForeArm", (-0.25, 0, 0)),
    ("RightHand_End", "RightHand", (-0.09, 0, 0)),
]
_CMU_NAMES = {"LeftUpLeg": "LeftUpLeg", "LeftToe": "LeftToeBase", "RightToe": "RightToeBase",
              "Spine2": "Spine1", "Spine1": "Spine", "Spine": "LowerBack", "LeftHand_End": "LeftFingerBase",
              "RightHand_End": "RightFingerBase"}


def cmu_skeleton() -> list:
    """The same body in CMU naming, with the LHipJoint/RHipJoint bones and a finger joint."""
    out = []
    for name, parent, off in LAFAN1:
        n, p = _CMU_NAMES.get(name, name), _CMU_NAMES.get(parent, parent) if parent else None
        if name in ("LeftUpLeg", "RightUpLeg"):
            hip = "LHipJoint" if name.startswith("Left") else "RHipJoint"
            out.append((hip, "Hips", (0, 0, 0)))
            p = hip
        if n.endswith("_End"):
            n = f"{p}_End"  # End Sites are named after their parent joint
        out.append((n, p, off))
    return out


def _rot_channels(order: str) -> list[str]:
    return [f"{a}rotation" for a in order]


def write_bvh(path: Path, skeleton: list, rotations: dict[str, np.ndarray], root_pos: np.ndarray, *,
              scale: float = 1.0, frame_time: float = 1 / 30, orders: dict[str, str] | None = None,
              z_up: bool = False) -> dict[str, str]:
    """Write a BVH: rotations name -> [T, 3] degrees in each joint's channel order; returns the orders used."""
    orders = dict(orders or {})
    children: dict[str | None, list] = {}
    for name, parent, off in skeleton:
        children.setdefault(parent, []).append((name, off))
    lines = ["HIERARCHY"]
    order_of: dict[str, str] = {}

    def conv(v):
        v = np.asarray(v, dtype=float) * scale
        return (v[0], -v[2], v[1]) if z_up else tuple(v)

    def emit(name, off, depth, root=False):
        ind = "  " * depth
        if name.endswith("_End"):
            lines.extend([f"{ind}End Site", f"{ind}{{", f"{ind}  OFFSET " + " ".join(f"{x:.6f}" for x in conv(off)),
                          f"{ind}}}"])
            return
        lines.append(f"{ind}{'ROOT' if root else 'JOINT'} {name}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}  OFFSET " + " ".join(f"{x:.6f}" for x in conv(off)))
        order = orders.get(name, "ZXY" if root else "ZYX")
        order_of[name] = order
        chans = (["Xposition", "Yposition", "Zposition"] if root else []) + _rot_channels(order)
        lines.append(f"{ind}  CHANNELS {len(chans)} " + " ".join(chans))
        for c, o in children.get(name, []):
            emit(c, o, depth + 1)
        lines.append(f"{ind}}}")

    # Z-up files hold the same motion: the world turns +90 deg about x, which maps a rotation
    # about y to one about z and a rotation about z to one about -y (conjugation).
    axis_map = {"X": ("X", 1.0), "Y": ("Z", 1.0), "Z": ("Y", -1.0)} if z_up else None
    if z_up:
        orders = {n: "".join(axis_map[a][0] for a in orders.get(n, "ZXY" if n == skeleton[0][0] else "ZYX"))
                  for n, _, _ in skeleton if not n.endswith("_End")}
    (root_name, root_off), = children[None]
    emit(root_name, root_off, 0, root=True)
    T = len(root_pos)
    lines += ["MOTION", f"Frames: {T}", f"Frame Time: {frame_time:.8f}"]
    joints = [n for n, _, _ in skeleton if not n.endswith("_End")]
    sign = {n: np.ones(3) for n in joints}
    if z_up:
        src = {n: "".join({"X": "X", "Z": "Y", "Y": "Z"}[a] for a in order_of[n]) for n in joints}
        sign = {n: np.array([axis_map[a][1] for a in src[n]]) for n in joints}
    for t in range(T):
        vals = list(conv(root_pos[t]))
        for n in joints:
            vals += list(rotations.get(n, np.zeros((T, 3)))[t] * sign[n])
        lines.append(" ".join(f"{v:.6f}" for v in vals))
    path.write_text("\n".join(lines) + "\n")
    return order_of


def reference_fk(skeleton: list, rotations: dict, root_pos: np.ndarray, orders: dict, scale: float = 1.0):
    """Independent FK with scipy (intrinsic Euler = BVH channel order): name -> [T, 3] positions."""
    T = len(root_pos)
    R, P = {}, {}
    for name, parent, off in skeleton:
        off = np.asarray(off) * scale
        if name.endswith("_End"):
            P[name] = P[parent] + R[parent].apply(off)
            continue
        local = Rotation.from_euler(orders[name].upper(), rotations.get(name, np.zeros((T, 3))), degrees=True)
        if parent is None:
            R[name], P[name] = local, root_pos * scale
        else:
            R[name], P[name] = R[parent] * local, P[parent] + R[parent].apply(off)
    return P


def squat_motion(skeleton_names: dict[str, str], T: int = 90, fps: float = 30.0):
    """Knee bends with flat, still feet and arms hanging and swinging: rotations (deg) + root path (m)."""
    t = np.arange(T) / fps
    theta = np.radians(12 + 12 * (1 - np.cos(2 * np.pi * t / 3.0)) / 2)   # 12..24 deg
    L = 0.43
    rots = {}
    rot = np.zeros((T, 3))

    def joint(k):  # rotations are (Z, Y, X) in the default ZYX order; X is the bending axis here
        return skeleton_names.get(k, k)

    for side in ("Left", "Right"):
        r = rot.copy()
        r[:, 2] = -np.degrees(theta)
        rots[joint(f"{side}UpLeg")] = r
        r = rot.copy()
        r[:, 2] = 2 * np.degrees(theta)
        rots[joint(f"{side}Leg")] = r
        r = rot.copy()
        r[:, 2] = -np.degrees(theta)
        rots[joint(f"{side}Foot")] = r
        a = rot.copy()
        a[:, 0] = -78 if side == "Left" else 78           # arms down from the T-pose
        a[:, 2] = 15 * np.sin(2 * np.pi * t / 2.0) * (1 if side == "Left" else -1)
        rots[joint(f"{side}Arm")] = a
        e = rot.copy()
        e[:, 1] = 25 if side == "Left" else -25
        rots[joint(f"{side}ForeArm")] = e
    root = np.zeros((T, 3))
    root[:, 1] = 0.95 - 2 * L * (1 - np.cos(theta))
    return rots, root


@pytest.fixture(scope="module")
def lafan_bvh(tmp_path_factory) -> Path:
    """A LAFAN1-named BVH in cm, Y up: a slow squat with arm swings (feet still)."""
    path = tmp_path_factory.mktemp("bvh") / "squat_lafan.bvh"
    rots, root = squat_motion({})
    write_bvh(path, LAFAN1, rots, root, scale=100.0)
    return path


# ----------------------------------------------------------------------------- BVH parsing


def test_bvh_matches_independent_fk_in_both_namings_units_and_up_axes(tmp_path):
    rng = np.random.default_rng(3)
    cases = [("lafan1", LAFAN1, 100.0, False), ("cmu", cmu_skeleton(), 1.0, True)]
    for profile_name, skel, scale, z_up in cases:
        T = 12
        names = [n for n, _, _ in skel if not n.endswith("_End")]
        rots = {n: rng.uniform(-40, 40, (T, 3)) for n in names}
        root = np.column_stack([np.linspace(0, 1, T), np.full(T, 0.95), np.linspace(0, 0.3, T)])
        orders = {n: o for n, o in zip(names, ["ZYX", "XYZ", "YZX", "ZXY", "XZY", "YXZ"] * 10, strict=False)}
        path = tmp_path / f"{profile_name}.bvh"
        used = write_bvh(path, skel, rots, root, scale=scale, orders=orders, z_up=z_up)
        bvh = parse_bvh(path)
        assert bvh.num_frames == T and math.isclose(bvh.fps, 30.0, rel_tol=1e-6)
        assert "Head_End" in bvh.names and bvh.channels[bvh.index("Hips")][:3] == ("Xposition", "Yposition",
                                                                                   "Zposition")
        y_orders = {n: orders.get(n, "ZYX") for n in names} if z_up else used
        ref = reference_fk(skel, rots, root, y_orders, scale)
        for n, p in ref.items():
            got = bvh.positions[:, bvh.index(n)]
            want = np.stack([p[:, 0], -p[:, 2], p[:, 1]], -1) if z_up else p
            np.testing.assert_allclose(got, want, atol=1e-4 * scale, err_msg=f"{profile_name}: {n}")
        # An upright motion mapped to keypoints: metres, z up, a human-sized body standing on its feet.
        rots, root = squat_motion({v: k for k, v in _CMU_NAMES.items()} if profile_name == "cmu" else {}, T=20)
        if profile_name == "cmu":
            rots = {_CMU_NAMES.get(k, k): v for k, v in rots.items()}
        write_bvh(path, skel, rots, root, scale=scale, z_up=z_up)
        kp = keypoints_from_bvh(parse_bvh(path), load_profile(profile_name))
        head = kp.pos("head")[:, 2] - kp.pos("left_toe")[:, 2]
        assert np.all(head > 1.4) and np.all(head < 1.9), (profile_name, head)
        assert np.all(kp.pos("left_hip")[:, 1] > kp.pos("right_hip")[:, 1]) or np.all(
            kp.pos("left_hip")[:, 0] != kp.pos("right_hip")[:, 0])
        assert kp.present[KP["left_hand"]] and np.isfinite(kp.pos("left_hand")).all()


def test_bvh_units_override_and_m_file(tmp_path):
    rots, root = squat_motion({}, T=10)
    write_bvh(tmp_path / "m.bvh", LAFAN1, rots, root, scale=1.0)
    write_bvh(tmp_path / "cm.bvh", LAFAN1, rots, root, scale=100.0)
    prof = load_profile("lafan1")
    a = keypoints_from_bvh(parse_bvh(tmp_path / "m.bvh"), prof)
    b = keypoints_from_bvh(parse_bvh(tmp_path / "cm.bvh"), prof)
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-5)
    c = keypoints_from_bvh(parse_bvh(tmp_path / "cm.bvh"), prof, units="m")  # forced wrong unit: 100x larger
    np.testing.assert_allclose(c.positions, 100 * b.positions, rtol=1e-6, atol=1e-6)


# ----------------------------------------------------------------------------- bad input


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


def test_bad_bvh_inputs_name_file_and_line(lafan_bvh, tmp_path):
    lines = _lines(lafan_bvh)
    motion = lines.index("MOTION")

    def bad(name: str, new_lines: list[str]) -> Path:
        p = tmp_path / name
        p.write_text("\n".join(new_lines) + "\n")
        return p

    cases = {
        "truncated_hierarchy": (lines[:20], r"truncated_hierarchy\.bvh:\d+: unexpected end of file"),
        "truncated_motion": (lines[:motion + 3 + 10], r"truncated_motion\.bvh:\d+: file ends after 10 of 90 frames"),
        "bad_offset": ([ln.replace("OFFSET 9.000000", "OFFSET abc", 1) for ln in lines],
                       r"bad_offset\.bvh:\d+: expected a number for OFFSET of 'LeftUpLeg', got 'abc'"),
        "bad_keyword": ([ln.replace("JOINT LeftLeg", "JIONT LeftLeg") for ln in lines],
                        r"bad_keyword\.bvh:\d+: joint 'LeftUpLeg': expected JOINT, End Site or '}', got 'JIONT'"),
        "zero_frames": (lines[:motion + 1] + ["Frames: 0", lines[motion + 2]],
                        r"zero_frames\.bvh:\d+: zero-length clip \(Frames: 0\)"),
    }
    short = lines.copy()
    short[motion + 3 + 4] = " ".join(short[motion + 3 + 4].split()[:-1])
    cases["channel_count"] = (short, rf"channel_count\.bvh:{motion + 3 + 5}: frame 4 has \d+ values, expected \d+")
    nan = lines.copy()
    vals = nan[motion + 3 + 2].split()
    vals[7] = "nan"  # Hips has 6 channels; the 8th value is LeftUpLeg's second channel (Yrotation)
    nan[motion + 3 + 2] = " ".join(vals)
    cases["nan_value"] = (nan, rf"nan_value\.bvh:{motion + 3 + 3}: frame 2: non-finite value nan for Yrotation "
                               r"of joint 'LeftUpLeg'")
    for name, (content, pattern) in cases.items():
        with pytest.raises(BvhError, match=pattern):
            parse_bvh(bad(f"{name}.bvh", content))


def test_profile_errors(lafan_bvh, tmp_path):
    bvh = parse_bvh(lafan_bvh)
    with pytest.raises(SkeletonError, match=r"unknown skeleton 'mixamo': use one of lafan1, cmu"):
        load_profile("mixamo")
    with pytest.raises(SkeletonError, match=r"names joints missing from the file: left_hip \(LeftUpLeg \| LeftHip\);"
                                            r" left_knee \(LeftLeg \| LeftKnee\)\. The file has: Hips"):
        keypoints_from_bvh(_renamed(bvh), load_profile("cmu"))
    # a user profile YAML, with a typo in a keypoint and a missing required one
    y = tmp_path / "mine.yaml"
    y.write_text("name: mine\nkeypoints:\n  pelvs: Hips\n")
    with pytest.raises(SkeletonError, match=r"mine\.yaml: keypoints\.pelvs: unknown keypoint"):
        load_profile(y)
    y.write_text("name: mine\nkeypoints:\n  pelvis: Hips\n")
    with pytest.raises(SkeletonError, match=r"mine\.yaml: keypoints: missing left_hip, left_knee"):
        load_profile(y)
    # a valid user profile for a renamed skeleton works like a built-in one
    renamed = _renamed(parse_bvh(lafan_bvh))
    y.write_text(Path(load_profile("lafan1").path).read_text().replace("left_hip: LeftUpLeg", "left_hip: LThigh")
                 .replace("left_knee: LeftLeg", "left_knee: [LKnee, LShin]").replace("name: lafan1", "name: mine"))
    kp = keypoints_from_bvh(renamed, load_profile(y))
    fresh = parse_bvh(lafan_bvh)
    np.testing.assert_allclose(kp.pos("left_knee"), fresh.positions[:, fresh.index("LeftLeg")] * 0.01 @ np.array(
        [[1, 0, 0], [0, 0, 1], [0, -1, 0]]), atol=1e-9)
    with pytest.raises(ConfigError, match=r"skeleton: unknown skeleton 'mixamo'"):
        build(RetargetConfig, {"skeleton": "mixamo"})
    with pytest.raises(ConfigError, match=r"procedural\.kinds\[1\]: unknown motion 'backflip'"):
        build(RetargetConfig, {"procedural": {"kinds": ["walk", "backflip"]}})
    with pytest.raises(ConfigError, match=r"ik\.position_weights\.elbo: unknown group"):
        build(RetargetConfig, {"ik": {"position_weights": {"elbo": 1.0}}})


def _renamed(bvh):
    """The LAFAN1 file seen through the CMU profile after renaming two joints away."""
    bvh.names = tuple({"LeftUpLeg": "LThigh", "LeftLeg": "LShin"}.get(n, n) for n in bvh.names)
    return bvh


# ----------------------------------------------------------------------------- G1 sites and IK


def test_g1_site_segments_are_pose_invariant():
    rng = np.random.default_rng(0)
    q = np.tile(default_q(), (200, 1))
    q[:, 7:] = rng.uniform(JOINT_LOWER * 0.6, JOINT_UPPER * 0.6)
    p = site_positions(q)
    for a, b in (("left_hip", "left_knee"), ("left_knee", "left_ankle"), ("right_shoulder", "right_elbow"),
                 ("left_elbow", "left_wrist")):
        d = np.linalg.norm(p[:, KP[b]] - p[:, KP[a]], axis=-1)
        assert d.std() < 0.002, (a, b, d.std())
    # pelvis, torso and feet are world-aligned at the zero pose: derived orientations need no offset
    r = site_rotations(np.r_[0, 0, 0, 0, 0, 0, 1.0, np.zeros(29)])
    for k in ("pelvis", "torso", "left_ankle", "right_ankle"):
        np.testing.assert_allclose(r[k][0], np.eye(3), atol=1e-9)
    kin = g1_kinematics()
    assert 0.04 < kin.ankle_sole_height < 0.07 and 0 < kin.toe_sole_height < 0.01


def _g1_motion(t: np.ndarray) -> np.ndarray:
    """Known G1 trajectory q(t) [T, 36]: floating 1 m up (no contacts), smooth joint sinusoids, elbows bent."""
    rng = np.random.default_rng(7)
    amp, ph, fr = rng.uniform(0.15, 0.4, 29), rng.uniform(0, 2 * np.pi, 29), rng.uniform(0.2, 0.7, 29)
    q = np.zeros((len(t), 36))
    q[:, 0], q[:, 1], q[:, 2] = 0.3 * t, 0.1 * np.sin(t), 1.0 + 0.05 * np.sin(2 * t)
    q[:, 3:7] = Rotation.from_euler("zyx", np.column_stack([0.4 * np.sin(0.5 * t), 0.1 * np.sin(t),
                                                            0.05 * np.cos(t)])).as_quat()
    q[:, 7:] = np.clip(DEFAULT_JOINT_POS + amp * np.sin(2 * np.pi * fr * t[:, None] + ph),
                       JOINT_LOWER + 0.05, JOINT_UPPER - 0.05)
    return q


def test_round_trip_recovers_g1_angles_and_positions():
    """Known G1 angles -> G1 FK keypoints (100 Hz) -> retarget (50 Hz) -> same angles and positions."""
    t_src = np.arange(301) / 100.0
    q_src = _g1_motion(t_src)
    rots = site_rotations(q_src)
    kin = g1_kinematics()
    clip = KeypointClip(name="g1_round_trip", kind="test", source="test:g1", fps=100.0,
                        positions=site_positions(q_src), present=np.ones(len(KEYPOINTS), bool),
                        rotations={k: rots[k] for k in ORIENTED_KEYPOINTS}, ground=Ground(0.0),
                        foot_rest_height={"ankle": kin.ankle_sole_height, "toe": kin.toe_sole_height})
    out = retarget_clip(clip, RetargetConfig())
    t_out = np.arange(out.num_frames) / 50.0
    q_true = _g1_motion(t_out)
    assert out.num_frames == 151
    assert abs(out.scaling.root - 1.0) < 0.01
    assert not out.contacts.any()
    err = np.abs(out.q[:, 7:] - q_true[:, 7:])
    assert err.max() < 0.05, f"max joint error {err.max():.4f} rad at {JOINT_NAMES[int(err.max(0).argmax())]}"
    pos_err = np.linalg.norm(site_positions(out.q) - site_positions(q_true), axis=-1)
    assert pos_err.max() < 0.01, f"max keypoint error {pos_err.max():.4f} m"
    assert out.kept, out.quality.reasons


def test_ik_that_cannot_converge_is_flagged():
    t_src = np.arange(101) / 50.0
    q_src = _g1_motion(t_src)
    clip = KeypointClip(name="hard", kind="test", source="test:hard", fps=50.0, positions=site_positions(q_src),
                        present=np.ones(len(KEYPOINTS), bool), ground=Ground(0.0),
                        foot_rest_height={"ankle": 0.05, "toe": 0.005})
    cfg = build(RetargetConfig, {"ik": {"max_iters": 1, "first_frame_iters": 1, "tol": 1e-9}})
    out = retarget_clip(clip, cfg)
    assert not out.kept
    assert any("IK did not converge on" in r for r in out.quality.reasons), out.quality.reasons
    assert out.quality.unconverged_frames > 90


# ----------------------------------------------------------------------------- procedural motions


def test_procedural_clips_are_plausible_and_pass_quality():
    body = proc.HumanBody()
    clips = [proc.stand_clip(3.0, 100), proc.walk_clip(1.4, 4.0, 100), proc.walk_clip(0.9, 4.0, 100, turn_rate=0.5),
             proc.jog_clip(2.0, 4.0, 100), proc.stairs_clip(True, 3, 0.15, 0.32, 100),
             proc.stairs_clip(False, 3, 0.15, 0.32, 100), proc.box_clip(0.3, 1.0, 100), proc.gap_clip(0.5, 0.5, 100)]
    kinds = {c.kind for c in clips}
    assert kinds == set(proc.KINDS)
    cfg = RetargetConfig()
    for c in clips:
        p = c.positions
        for side in ("left", "right"):
            a, toe = p[:, KP[f"{side}_ankle"]], p[:, KP[f"{side}_toe"]]
            still = np.linalg.norm(np.diff(a, axis=0), axis=-1) < 1e-12
            g = c.ground.height_at(a[1:, 0], a[1:, 1])
            # stance: flat (ankle and toe at their rest heights above the terrain) and still
            np.testing.assert_allclose(a[1:][still, 2] - g[still], body.ankle_height, atol=1e-9)
            np.testing.assert_allclose(toe[1:][still, 2] - c.ground.height_at(toe[1:][still, 0], toe[1:][still, 1]),
                                       body.toe_height, atol=1e-9)
            # never below the terrain: the whole footprint (at the foot's pitch) clears it
            yaw = np.arctan2(toe[:, 1] - a[:, 1], toe[:, 0] - a[:, 0])
            el = np.arctan2(toe[:, 2] - a[:, 2], np.hypot(toe[:, 0] - a[:, 0], toe[:, 1] - a[:, 1]))
            pitch = -(el - math.atan2(body.toe_height - body.ankle_height, body.toe_forward))
            need = proc.swing_floor(c.ground, body, a[:, 0], a[:, 1], yaw, pitch, 0.0)
            assert np.all(a[:, 2] >= need - 1e-6), (c.name, side, float((need - a[:, 2]).max()))
        out = retarget_clip(c, cfg)
        assert out.kept, (c.name, out.quality.reasons)
        assert out.quality.penetration_max <= cfg.quality.max_penetration_m
        assert out.quality.foot_skate_max <= cfg.quality.max_foot_skate_m
        assert out.contacts.any(axis=0).all(), c.name     # both feet touch down
        assert np.all(out.q[:, 7:] >= JOINT_LOWER - 1e-9) and np.all(out.q[:, 7:] <= JOINT_UPPER + 1e-9)


# ----------------------------------------------------------------------------- stage outputs


def test_stage_outputs_schema_amp_layout_and_drop_reporting(tmp_path, capsys):
    cfg = build(RetargetConfig, {"procedural": {"kinds": ["stand", "walk", "gap"], "duration_s": 3.0,
                                                "walk_speeds": [1.0]},
                                 "quality": {"max_foot_skate_m": 0.002}})  # walking skates > 2 mm: dropped
    ctx = StageContext.standalone("motion_retarget", tmp_path / "out")
    run(cfg, ctx)
    log = capsys.readouterr().out
    out = tmp_path / "out"
    qd = pq.read_table(out / "quality.parquet").to_pydict()
    assert qd["clip"] == ["stand", "walk_1.0", "gap_stride_0.50"]
    dropped = [c for c, k in zip(qd["clip"], qd["kept"], strict=True) if not k]
    assert dropped and "stand" not in dropped
    for c in dropped:
        i = qd["clip"].index(c)
        assert qd["verdict"][i] == "dropped" and "foot skate" in qd["reason"][i]
        assert f"DROPPED {c}" in log and "foot skate" in log
    for col in ("ik_residual_max_left_wrist_m", "ik_residual_mean_pelvis_m", "joint_limit_violations",
                "foot_skate_max_m", "penetration_max_m", "ik_unconverged_frames"):
        assert col in qd
    t = pq.read_table(out / "motions.parquet")
    md = {k.decode(): v.decode() for k, v in t.schema.metadata.items()}
    assert json.loads(md["joint_names"]) == list(JOINT_NAMES)
    assert json.loads(md["fps"]) == 50.0
    assert json.loads(md["amp_layout"]) == [["projected_gravity", 3], ["joint_pos", 29], ["joint_vel", 29],
                                            ["base_lin_vel", 3], ["base_ang_vel", 3]]
    hashes = json.loads(md["source_hashes"])
    assert set(hashes) == {"procedural:stand", "procedural:walk_1.0", "procedural:gap_stride_0.50"}
    assert all(h.startswith("blake3:") and len(h) == 7 + 64 for h in hashes.values())
    clips = {c["clip"]: c for c in json.loads(md["clips"])}
    kept = [c for c in qd["clip"] if c not in dropped]
    assert sorted(set(t.column("clip").to_pylist())) == sorted(kept)
    assert t.schema.field("amp_state").type.list_size == AMP_DIM == 67
    d = t.to_pydict()
    amp = np.array(d["amp_state"])
    parts = split(amp)
    np.testing.assert_allclose(parts["projected_gravity"], np.array(d["projected_gravity"]), atol=1e-6)
    np.testing.assert_allclose(parts["joint_pos"] + DEFAULT_JOINT_POS, np.array(d["joint_pos"]), atol=1e-5)
    np.testing.assert_allclose(parts["joint_vel"], JOINT_VEL_SCALE * np.array(d["joint_vel"]), atol=1e-5)
    np.testing.assert_allclose(parts["base_lin_vel"], np.array(d["base_lin_vel"]), atol=1e-6)
    np.testing.assert_allclose(parts["base_ang_vel"], np.array(d["base_ang_vel"]), atol=1e-6)
    assert SLICES["base_ang_vel"] == slice(64, 67)
    # standing still: gravity straight down in the base frame, tiny velocities
    s = clips["stand"]
    rows = slice(s["start_row"], s["start_row"] + s["frames"])
    np.testing.assert_allclose(parts["projected_gravity"][rows, 2], -1.0, atol=0.01)
    assert np.abs(np.array(d["base_lin_vel"])[rows]).max() < 0.2
    assert all(np.array(d["contact_left"])[rows]) and all(np.array(d["contact_right"])[rows])
    # frames of one clip are consecutive, time advances at 1/fps
    frames, times = np.array(d["frame"])[rows], np.array(d["time"])[rows]
    np.testing.assert_array_equal(frames, np.arange(s["frames"]))
    np.testing.assert_allclose(np.diff(times), 0.02, atol=1e-6)
    quat = np.array(d["root_quat_wxyz"])
    np.testing.assert_allclose(np.linalg.norm(quat, axis=-1), 1.0, atol=1e-5)
    # MCAP: link poses and joint states per frame of every clip (dropped ones too), decodable
    tf = js = 0
    for topic, _, msg in read_messages(out / "motions.mcap"):
        if topic == "/tf":
            tf += 1
            assert len(msg.transforms) == 39 and msg.transforms[0].parent_frame_id == "world"
        elif topic == "/joint_states":
            js += 1
            assert [j.name for j in msg.joints] == list(JOINT_NAMES)
    assert tf == js == sum(qd["frames"])
    assert set(read_metadata(out / "motions.mcap")) == {f"clip:{c}" for c in qd["clip"]}
    assert sorted(p.name for p in (out / "plots").iterdir()) == sorted(
        [f"{c}.png" for c in qd["clip"]] + ["joint_stats.png"])
    # joint_stats.parquet: each joint's spread over the kept frames, as motions.parquet has them
    js = pq.read_table(out / "joint_stats.parquet").to_pydict()
    q_kept = np.array(d["joint_pos"])
    assert js["joint"] == list(JOINT_NAMES) and js["frames"][0] == len(q_kept)
    np.testing.assert_allclose(js["pos_std_rad"], q_kept.std(axis=0), atol=1e-5)
    np.testing.assert_allclose(js["pos_range_rad"], np.ptp(q_kept, axis=0), atol=1e-5)
    np.testing.assert_allclose(js["vel_std_radps"], np.array(d["joint_vel"]).std(axis=0), rtol=1e-4, atol=1e-5)
    assert js["held_still"] == [bool(v < 0.02) for v in js["pos_std_rad"]]
    assert "joints the kept reference holds still (std < 0.02 rad):" in log


LEGITIMATELY_STILL = {"left_wrist_yaw_joint", "right_wrist_yaw_joint"}
"""Joints the G1 holds near-still while walking (see the stage README): radial/ulnar deviation."""


def test_cpu_profile_reference_moves_every_joint_but_the_wrist_yaws(tmp_path):
    """The cpu profile's kept procedural set: every joint std >= 0.02 rad but the wrist yaws."""
    from shared.pipeline.spec import load
    from stages.motion_retarget.dataset import joint_stats

    cfg = load(Path(__file__).resolve().parents[1] / "pipeline.yaml").resolve_params("cpu")["motion_retarget"]
    clips = [retarget_clip(c, cfg) for c in proc_clips(cfg)]
    kept = [c for c in clips if c.kept]
    assert len(kept) == len(clips), [(c.name, c.quality.reasons) for c in clips if not c.kept]
    stats = joint_stats(kept).to_pydict()
    std = dict(zip(stats["joint"], stats["pos_std_rad"], strict=True))
    low = {j for j, v in std.items() if v < 0.02}
    assert low == LEGITIMATELY_STILL, {j: round(std[j], 4) for j in low ^ LEGITIMATELY_STILL}
    # the joints the discriminator used to separate on (issue: std 0.001-0.07) now move like a person's
    for j in ("waist_pitch_joint", "waist_roll_joint", "left_shoulder_roll_joint", "left_wrist_roll_joint"):
        assert std[j] >= 0.03, (j, std[j])


def proc_clips(cfg):
    from stages.motion_retarget.sources import procedural_clips

    return procedural_clips(cfg.procedural)[0]


def test_foxglove_mcap_writer_round_trip(tmp_path):
    path = tmp_path / "rec.mcap"
    quats = Rotation.from_euler("z", [[0.0], [0.5]]).as_quat()
    with McapRecorder(path) as rec:
        rec.link_poses(5_000_000_000, ["pelvis", "torso_link"], np.array([[0, 0, 0.8], [0, 0, 1.0]]), quats)
        rec.joint_states(5_000_000_000, ["a", "b"], np.array([0.1, -0.2]), np.array([1.0, 2.0]))
        rec.metadata("info", {"robot": "g1"})
        with pytest.raises(ValueError, match=r"link_poses: expected positions \[2, 3\]"):
            rec.link_poses(1, ["a", "b"], np.zeros((3, 3)), quats)
    msgs = list(read_messages(path))
    assert [m[0] for m in msgs] == ["/tf", "/joint_states"]
    tf = msgs[0][2]
    assert tf.transforms[1].child_frame_id == "torso_link" and tf.transforms[1].translation.z == 1.0
    assert abs(tf.transforms[1].rotation.z - quats[1][2]) < 1e-12 and tf.transforms[0].timestamp.seconds == 5
    js = msgs[1][2]
    assert [(j.name, j.position, j.velocity) for j in js.joints] == [("a", 0.1, 1.0), ("b", -0.2, 2.0)]
    assert read_metadata(path) == {"info": {"robot": "g1"}}


# ----------------------------------------------------------------------------- standalone CLI


def test_cli_retargets_a_bvh_file_and_writes_the_three_files(lafan_bvh, tmp_path, capsys):
    out = tmp_path / "cli_out"
    assert cli_main([str(lafan_bvh), "--skeleton", "lafan1", "--out", str(out)]) == 0
    for f in ("motions.parquet", "motions.mcap", "quality.parquet", "plots/squat_lafan.png"):
        assert (out / f).is_file(), f
    q = pq.read_table(out / "quality.parquet").to_pydict()
    assert q["clip"] == ["squat_lafan"] and q["kept"] == [True], q["reason"]
    t = pq.read_table(out / "motions.parquet")
    assert t.num_rows == q["frames"][0] == 149    # 90 frames at 30 Hz -> 2.967 s at 50 Hz
    md = json.loads(t.schema.metadata[b"source_hashes"])
    assert list(md) == [str(lafan_bvh)]
    assert np.array(t.column("contact_left").to_pylist()).mean() > 0.9  # feet still in a squat
    knees = np.array(t.column("joint_pos").to_pylist())[:, JOINT_NAMES.index("left_knee_joint")]
    assert knees.max() - knees.min() > 0.2                               # the squat shows in the knee
    assert sum(1 for _ in read_messages(out / "motions.mcap", topics=["/tf"])) == 149


def test_cli_help():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "stages.motion_retarget", "--help"], capture_output=True, text=True,
                       cwd=Path(__file__).resolve().parents[1], timeout=60)
    assert r.returncode == 0 and "--skeleton" in r.stdout and "--out" in r.stdout and "lafan1, cmu" in r.stdout


def test_cli_bad_input_writes_nothing(lafan_bvh, tmp_path, capsys):
    broken = tmp_path / "broken.bvh"
    broken.write_text("\n".join(_lines(lafan_bvh)[:-30]) + "\n")
    out = tmp_path / "nothing"
    assert cli_main([str(lafan_bvh), str(broken), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "broken.bvh:" in err and "file ends after 60 of 90 frames" in err
    assert not out.exists()
    assert not any(p.name.startswith(".nothing") for p in tmp_path.iterdir())
    assert cli_main([str(lafan_bvh), "--skeleton", "mixamo", "--out", str(out)]) == 2
    assert "unknown skeleton 'mixamo'" in capsys.readouterr().err
    assert not out.exists()


# ----------------------------------------------------------------------------- real and human-proportioned mocap

FIXTURES = Path(__file__).parent / "fixtures" / "mocap"


def _assert_gates(q: dict, frames: int) -> None:
    """The issue's gates on one quality.parquet row (the stage's drop thresholds, asserted as numbers)."""
    assert q["ik_residual_mean_m"] <= 0.04, q["ik_residual_mean_m"]
    assert q["ik_residual_max_m"] <= 0.15, q["ik_residual_max_m"]
    assert q["ik_unconverged_frames"] <= 0.05 * frames, q["ik_unconverged_frames"]
    assert q["joint_limit_excess_max_rad"] <= 0.05, (q["joint_limit_excess_max_rad"], q["joint_limit_excess_joint"])
    assert q["foot_skate_max_m"] <= 0.03, q["foot_skate_max_m"]
    assert q["kept"], q["reason"]


@pytest.mark.parametrize("name", ["cmu_131_02.bvh", "cmu_131_02_metres.bvh"])
def test_real_cmu_walk_is_kept_and_walks(name, tmp_path, capsys):
    """The real CMU 131_02 walk (3dsMax-friendly naming, ASF units or metres) through the CLI."""
    out = tmp_path / "out"
    assert cli_main([str(FIXTURES / name), "--skeleton", "cmu", "--out", str(out), "--no-mcap", "--no-plots"]) == 0
    assert "kept    cmu_131_02" in capsys.readouterr().out
    q = pq.read_table(out / "quality.parquet").to_pylist()[0]
    _assert_gates(q, q["frames"])
    assert q["frames"] == 520 and abs(q["duration_s"] - 10.38) < 0.01      # 1247 frames at 120 Hz -> 50 Hz
    # It comes out as a walk: the base travels, both feet step in turn, knees fold in swing.
    t = pq.read_table(out / "motions.parquet")
    root = np.stack(t["root_pos"].to_numpy(zero_copy_only=False))
    assert np.linalg.norm(root[-1, :2] - root[0, :2]) > 1.0
    assert 0.70 < root[:, 2].min() and root[:, 2].max() < 0.85             # upright G1 pelvis heights
    from stages.motion_retarget.contacts import runs
    for side in ("left", "right"):
        assert len(runs(np.array(t[f"contact_{side}"]))) >= 8, side
    q_j = np.stack(t["joint_pos"].to_numpy(zero_copy_only=False))
    for side in ("left", "right"):
        knee = q_j[:, JOINT_NAMES.index(f"{side}_knee_joint")]
        assert knee.max() - knee.min() > 0.7, (side, knee.min(), knee.max())


def test_cmu_profile_resolves_shoulders_from_the_hierarchy(tmp_path):
    from stages.motion_retarget.skeletons import resolve_joints

    cmu = load_profile("cmu")
    # 3dsMax-friendly: LeftShoulder is the shoulder (parent of LeftElbow), LeftCollar the clavicle.
    real = parse_bvh(FIXTURES / "cmu_131_02.bvh")
    j = {k: real.names[i] for k, i in resolve_joints(cmu, real).items()}
    assert (j["left_shoulder"], j["left_elbow"], j["left_wrist"]) == ("LeftShoulder", "LeftElbow", "LeftWrist")
    assert (j["right_shoulder"], j["left_hip"], j["torso"]) == ("RightShoulder", "LeftHip", "Chest2")
    # MotionBuilder-friendly: LeftShoulder is the clavicle above LeftArm; LeftArm is the shoulder.
    path = tmp_path / "mb.bvh"
    rots, root = squat_motion(_CMU_NAMES)
    write_bvh(path, cmu_skeleton(), rots, root, scale=100.0)
    mb = parse_bvh(path)
    assert mb.names[mb.parents[mb.names.index("LeftArm")]] == "LeftShoulder"
    # The profile order does not decide: with LeftShoulder listed first, the hierarchy still does.
    y = tmp_path / "order.yaml"
    y.write_text(Path(cmu.path).read_text().replace("[LeftArm, LeftUpperArm, LeftShoulder]",
                                                     "[LeftShoulder, LeftUpperArm, LeftArm]"))
    for prof in (cmu, load_profile(y)):
        assert mb.names[resolve_joints(prof, mb)["left_shoulder"]] == "LeftArm"
        assert real.names[resolve_joints(prof, real)["left_shoulder"]] == "LeftShoulder"
    # A candidate that is not above the elbow is refused by name.
    y.write_text(Path(cmu.path).read_text().replace("[LeftArm, LeftUpperArm, LeftShoulder]", "[Head]"))
    with pytest.raises(SkeletonError, match=r"left_shoulder: none of the joints Head is above LeftElbow"):
        resolve_joints(load_profile(y), real)


def _arc(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """[T, 3, 3] shortest-arc rotations taking unit vectors u [T, 3] to v [T, 3]."""
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    v = v / np.linalg.norm(v, axis=-1, keepdims=True)
    axis = np.cross(u, v)
    s = np.linalg.norm(axis, axis=-1, keepdims=True)
    ang = np.arctan2(s[:, 0], (u * v).sum(-1))
    rv = np.where(s > 1e-12, axis / np.maximum(s, 1e-12), 0.0) * ang[:, None]
    return Rotation.from_rotvec(rv).as_matrix()


# A human-proportioned, CMU-like skeleton (3dsMax-friendly names), offsets in body axes
# (forward, left, up) at the rest pose: the root sits 10 cm above and 3 cm behind the hip
# centre, the thighs and shanks are angled 20 deg outward at rest (as CMU's are), hips are
# 18 cm apart (the G1's: 23 cm), clavicles carry the shoulders.
_SIN20, _COS20 = math.sin(math.radians(20)), math.cos(math.radians(20))
HUMAN = [
    ("Hips", None, (0, 0, 0)),
    ("LHipJoint", "Hips", (0, 0, 0)), ("LeftHip", "LHipJoint", (0.03, 0.09, -0.10)),
    ("LeftKnee", "LeftHip", (0, 0.44 * _SIN20, -0.44 * _COS20)),
    ("LeftAnkle", "LeftKnee", (0, 0.43 * _SIN20, -0.43 * _COS20)), ("LeftToe", "LeftAnkle", (0.14, 0, -0.055)),
    ("LeftToe_End", "LeftToe", (0.05, 0, 0)),
    ("RHipJoint", "Hips", (0, 0, 0)), ("RightHip", "RHipJoint", (0.03, -0.09, -0.10)),
    ("RightKnee", "RightHip", (0, -0.44 * _SIN20, -0.44 * _COS20)),
    ("RightAnkle", "RightKnee", (0, -0.43 * _SIN20, -0.43 * _COS20)), ("RightToe", "RightAnkle", (0.14, 0, -0.055)),
    ("RightToe_End", "RightToe", (0.05, 0, 0)),
    ("lowerback", "Hips", (0, 0, 0)), ("Chest", "lowerback", (0.015, 0, 0.10)), ("Chest2", "Chest", (0.015, 0, 0.10)),
    ("lowerneck", "Chest2", (0, 0, 0.17)), ("Neck", "lowerneck", (0.01, 0, 0.08)), ("Head", "Neck", (0.02, 0, 0.09)),
    ("Head_End", "Head", (0, 0, 0.15)),
    ("LeftCollar", "Chest2", (0, 0, 0.12)), ("LeftShoulder", "LeftCollar", (0, 0.18, 0.05)),
    ("LeftElbow", "LeftShoulder", (0, 0, -0.29)), ("LeftWrist", "LeftElbow", (0, 0, -0.26)),
    ("LFingers", "LeftWrist", (0, 0, -0.09)), ("LFingers_End", "LFingers", (0, 0, -0.05)),
    ("RightCollar", "Chest2", (0, 0, 0.12)), ("RightShoulder", "RightCollar", (0, -0.18, 0.05)),
    ("RightElbow", "RightShoulder", (0, 0, -0.29)), ("RightWrist", "RightElbow", (0, 0, -0.26)),
    ("RFingers", "RightWrist", (0, 0, -0.09)), ("RFingers_End", "RFingers", (0, 0, -0.05)),
]
# Body axes -> file axes of a Y-up BVH facing +x: (forward, left, up) -> (x, y, z) = (forward, up, -left).
_B = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])


def human_walk_bvh(path: Path, speed: float = 1.2, seconds: float = 6.0, fps: float = 60.0) -> dict:
    """Write a walk of the HUMAN skeleton (Y up, cm) that follows the procedural gait; returns its keypoints."""
    from stages.motion_retarget.frames import pelvis_frame, torso_frame

    clip = proc.walk_clip(speed, seconds, fps)
    P = clip.positions                                           # world, z up: body axes = world axes here
    skel = {n: (par, np.array(off, dtype=float)) for n, par, off in HUMAN}
    G: dict[str, np.ndarray] = {}                                 # global rotations, world frame
    X: dict[str, np.ndarray] = {}                                 # global positions
    hipc = 0.5 * (P[:, KP["left_hip"]] + P[:, KP["right_hip"]])
    G["Hips"] = pelvis_frame(np.where(np.isnan(P), 0.0, P))       # y along the hip line, z toward the chest
    X["Hips"] = hipc + G["Hips"] @ np.array([-0.03, 0.0, 0.10])
    trunk = torso_frame(P)
    aim = {"LeftHip": "left_knee", "LeftKnee": "left_ankle", "LeftAnkle": "left_toe",
           "RightHip": "right_knee", "RightKnee": "right_ankle", "RightAnkle": "right_toe",
           "LeftShoulder": "left_elbow", "LeftElbow": "left_wrist", "LeftWrist": "left_hand",
           "RightShoulder": "right_elbow", "RightElbow": "right_wrist", "RightWrist": "right_hand"}
    child = {par: n for n, par, _ in HUMAN if par and not n.endswith("_End") and par in aim}
    for name, parent, _ in HUMAN[1:]:
        if name.endswith("_End"):
            continue
        X[name] = X[parent] + G[parent] @ skel[name][1]
        if name == "Chest":        # the spine shares the pelvis -> trunk rotation
            rel = Rotation.from_matrix(np.transpose(G["Hips"], (0, 2, 1)) @ trunk)
            G[name] = G["Hips"] @ Rotation.from_rotvec(0.5 * rel.as_rotvec()).as_matrix()
        elif name == "Chest2":
            G[name] = trunk
        elif name in aim:          # swing the bone from where the parent carries it onto the gait's direction
            u = G[parent] @ skel[child[name]][1]
            G[name] = _arc(u, P[:, KP[aim[name]]] - X[name]) @ G[parent]
        else:
            G[name] = G[parent]
    rotations = {}
    for name, parent, _ in HUMAN:
        if name.endswith("_End"):
            continue
        local = G[name] if parent is None else np.transpose(G[parent], (0, 2, 1)) @ G[name]
        order = "ZXY" if parent is None else "ZYX"
        rotations[name] = Rotation.from_matrix(_B @ local @ _B.T).as_euler(order, degrees=True)
    skeleton = [(n, par, tuple(_B @ np.array(off))) for n, par, off in HUMAN]
    write_bvh(path, skeleton, rotations, X["Hips"] @ _B.T, scale=100.0, frame_time=1.0 / fps)
    return {"clip": clip, "X": X}


def test_human_proportioned_bvh_walk_passes_the_gates(tmp_path):
    """Angled thighs, a root off the hip centre, 18 cm hips, clavicles: a walk retargets within every gate."""
    path = tmp_path / "human_walk.bvh"
    made = human_walk_bvh(path)
    bvh = parse_bvh(path)
    kp = keypoints_from_bvh(bvh, load_profile("cmu"))
    # The file is what was built: the legs follow the gait (to the mm: the BVH bones keep their
    # lengths where the gait over-reaches), the root is 10 cm above the hip centre.
    clip = made["clip"]
    for k in ("left_ankle", "right_knee", "left_toe"):
        assert np.linalg.norm(kp.pos(k) - clip.pos(k), axis=-1).max() < 0.01, k
    hipc = 0.5 * (kp.pos("left_hip") + kp.pos("right_hip"))
    assert np.linalg.norm(kp.pos("pelvis") - hipc, axis=-1).min() > 0.09
    out = retarget_clip(kp, RetargetConfig())
    q = out.quality
    finite = [v for v in q.residual_mean.values() if np.isfinite(v)]
    row = {"ik_residual_mean_m": float(np.mean(finite)), "ik_residual_max_m": max(
        v for v in q.residual_max.values() if np.isfinite(v)), "ik_unconverged_frames": q.unconverged_frames,
        "joint_limit_excess_max_rad": q.limit_excess_max, "joint_limit_excess_joint": q.limit_excess_joint,
        "foot_skate_max_m": q.foot_skate_max, "kept": q.kept, "reason": "; ".join(q.reasons)}
    _assert_gates(row, out.num_frames)
    # G1-sized stride: the base moves at ~0.73 of the human's 1.2 m/s once the walk is under way.
    mid = slice(out.num_frames // 3, 2 * out.num_frames // 3)
    assert 0.6 < out.vel.base_lin_vel[mid, 0].mean() < 1.1, out.vel.base_lin_vel[mid, 0].mean()


def test_a_split_is_dropped_for_joint_limits():
    """A front split with flat feet needs ankle pitch far past the G1's range: dropped, naming the limit."""
    body = proc.HumanBody()
    fps, T = 50.0, 151
    s = np.clip(np.arange(T) / (T - 1) * 1.5, 0, 1)             # into the split over 2 s, then hold
    d = 0.08 + 0.62 * s                                          # ankle half-distance along x
    leg = body.thigh + body.shank
    z_hip = np.sqrt(leg ** 2 * 0.998 - d ** 2) + body.ankle_height
    P = np.full((T, len(KEYPOINTS), 3), np.nan)
    P[:, KP["pelvis"]] = np.stack([np.zeros(T), np.zeros(T), z_hip], -1)
    for side, sgn, fwd in (("left", 1, 1), ("right", -1, -1)):
        hip = P[:, KP["pelvis"]] + [0, sgn * body.hip_half_width, 0]
        ankle = np.stack([fwd * d, np.full(T, sgn * body.hip_half_width), np.full(T, body.ankle_height)], -1)
        P[:, KP[f"{side}_hip"]] = hip
        P[:, KP[f"{side}_ankle"]] = ankle
        P[:, KP[f"{side}_knee"]] = hip + body.thigh / leg * (ankle - hip)
        P[:, KP[f"{side}_toe"]] = ankle + [body.toe_forward, 0, body.toe_height - body.ankle_height]
        sh = P[:, KP["pelvis"]] + [0, sgn * body.shoulder_half_width, body.shoulder_height]
        P[:, KP[f"{side}_shoulder"]] = sh
        P[:, KP[f"{side}_elbow"]] = sh - [0, 0, body.upper_arm]
        P[:, KP[f"{side}_wrist"]] = sh - [0, 0, body.upper_arm + body.forearm]
    P[:, KP["torso"]] = P[:, KP["pelvis"]] + [0, 0, body.torso_height]
    P[:, KP["head"]] = P[:, KP["pelvis"]] + [0, 0, body.head_height]
    present = np.ones(len(KEYPOINTS), bool)
    present[[KP["left_hand"], KP["right_hand"]]] = False
    clip = KeypointClip(name="split", kind="test", source="test:split", fps=fps, positions=P, present=present,
                        ground=Ground(0.0), foot_rest_height={"ankle": body.ankle_height, "toe": body.toe_height})
    out = retarget_clip(clip, RetargetConfig())
    assert not out.kept
    assert out.contacts[-20:].all(), "both feet stay planted in the split"
    reason = next((r for r in out.quality.reasons if r.startswith("joint limits exceeded")), None)
    assert reason is not None, out.quality.reasons
    assert out.quality.limit_excess_max > 0.2
    assert re.search(r"at (left|right)_(ankle_pitch|hip_pitch|knee)_joint", reason), reason
