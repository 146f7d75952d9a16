"""The deploy runtime without the gate: CRC, manifest, bundle parsing, joint mapping, safety trips,
state machine, observation and depth parity with training, loopback DDS, torch-free import."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from deploy_bundles import lowstate, make_bundle

from shared import g1
from shared import policy_obs as pobs
from stages.deploy.runtime import dds
from stages.deploy.runtime.bundle import load_bundle
from stages.deploy.runtime.controller import Controller
from stages.deploy.runtime.crc import (
    _REV8,
    LOWCMD_STRUCT,
    _bitrev32,
    crc32_core,
    crc32_words,
    lowcmd_crc,
    pack_lowcmd,
)
from stages.deploy.runtime.depth import DepthProcessor, reproject
from stages.deploy.runtime.g1_motors import SDK_INDEX, SDK_JOINT_ORDER
from stages.deploy.runtime.manifest import BundleError
from stages.deploy.runtime.messages import LowCmd_, MotorCmd_
from stages.deploy.runtime.observation import ObservationBuilder
from stages.deploy.runtime.policy import OnnxPolicy
from stages.deploy.runtime.safety import SafetyConfig
from stages.deploy.runtime.state_machine import Mode

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = g1.DEFAULT_JOINT_POS


@pytest.fixture(scope="module")
def stand_bundle(tmp_path_factory) -> Path:
    return make_bundle(tmp_path_factory.mktemp("stand"))


def controller(bundle: Path, **safety) -> Controller:
    b = load_bundle(bundle)
    return Controller(b, OnnxPolicy(b), SafetyConfig(**safety), ramp_s=0.1)


# ---------------------------------------------------------------- CRC
def test_crc_matches_the_published_check_value_and_the_bitwise_transcription() -> None:
    # CRC-32/MPEG-2 catalogue check value (poly 04C11DB7, init FFFFFFFF, no reflection, no xorout) of
    # "123456789" = 0x0376E6E7: the zlib route used at runtime reproduces it
    assert _bitrev32(zlib.crc32(b"123456789".translate(_REV8))) ^ 0xFFFFFFFF == 0x0376E6E7
    # crc32_core fed MSB first: the words 0x31323334 0x35363738 are the bytes "12345678"
    assert crc32_core([0x31323334, 0x35363738]) == 0x49E3C2FB
    assert crc32_words(bytes.fromhex("34333231" "38373635")) == 0x49E3C2FB  # the same words, little-endian
    rng = np.random.default_rng(0)
    for n in (1, 3, 250):
        w = rng.integers(0, 2**32, n, dtype=np.uint64)
        assert crc32_words(w.astype("<u4").tobytes()) == crc32_core(w)


def test_lowcmd_crc_vectors_cover_the_c_struct_without_the_crc_word() -> None:
    assert LOWCMD_STRUCT.size == 1004  # 2 B + pad, 35 x 28 B, reserve 16 B, crc 4 B: 251 words
    zero = LowCmd_()
    # derived with crc32_core over the 250 zero-filled struct words (documented vector)
    assert lowcmd_crc(zero) == crc32_core([0] * 250) == 0xFE172F9F
    cmd = LowCmd_(mode_pr=0, mode_machine=5,
                  motor_cmd=[MotorCmd_(mode=1, q=0.1 * i, dq=0.0, tau=0.0, kp=40.0, kd=2.5) for i in range(35)])
    words = np.frombuffer(pack_lowcmd(0, 5, [(1, 0.1 * i, 0.0, 0.0, 40.0, 2.5, 0) for i in range(35)]), "<u4")
    assert lowcmd_crc(cmd) == crc32_core(words[:-1])
    before = lowcmd_crc(cmd)
    cmd.crc = 123  # the crc field itself is not covered
    assert lowcmd_crc(cmd) == before
    cmd.motor_cmd[28].kp = 40.5  # one field of the last used motor changes it
    assert lowcmd_crc(cmd) != before


# ---------------------------------------------------------------- bundle and manifest
def test_bundle_carries_gains_at_full_precision_and_motor_indices(stand_bundle: Path) -> None:
    doc = yaml.safe_load((stand_bundle / "bundle.yaml").read_text())
    kp = {j["name"]: j["kp"] for j in doc["joints"]}
    assert kp["left_knee_joint"] == float(g1.ACTUATORS.kp[g1.JOINT_INDEX["left_knee_joint"]])  # not rounded
    assert [j["sdk_index"] for j in doc["joints"]] == list(range(29))
    assert doc["observation"]["history"]["frames"] == 8 and doc["control"]["dt"] == 0.02
    assert doc["policy"]["inputs"] == {"history": [1, 8, 96]} and doc["policy"]["opset"] == 18
    import onnx

    meta = {p.key: p.value for p in onnx.load(str(stand_bundle / "policy.onnx")).metadata_props}
    assert json.loads(meta["deploy_bundle"])["joints"] == doc["joints"]  # the same metadata inside the ONNX
    manifest = json.loads((stand_bundle / "manifest.json").read_text())
    assert set(manifest["files"]) == {"policy.onnx", "bundle.yaml"}


def test_tampered_or_incomplete_bundle_is_refused(tmp_path: Path, stand_bundle: Path) -> None:
    import shutil

    b = tmp_path / "b"
    shutil.copytree(stand_bundle, b)
    text = (b / "bundle.yaml").read_text()
    (b / "bundle.yaml").write_text(text.replace("kp: 40.", "kp: 41.", 1))
    with pytest.raises(BundleError, match=r"bundle.yaml: SHA-256 does not match manifest.json"):
        load_bundle(b)
    (b / "bundle.yaml").write_text(text)
    load_bundle(b)
    (b / "extra.onnx").write_bytes(b"x")
    with pytest.raises(BundleError, match=r"not in manifest.json: \['extra.onnx'\]"):
        load_bundle(b)
    (b / "extra.onnx").unlink()
    (b / "policy.onnx").unlink()
    with pytest.raises(BundleError, match=r"policy.onnx: listed in manifest.json but missing"):
        load_bundle(b)
    (b / "manifest.json").unlink()
    with pytest.raises(BundleError, match="manifest.json: missing"):
        load_bundle(b)


def _rewrite(bundle: Path, edit) -> None:
    from stages.deploy.runtime.manifest import write_manifest

    doc = yaml.safe_load((bundle / "bundle.yaml").read_text())
    edit(doc)
    (bundle / "bundle.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    write_manifest(bundle)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["joints"][3].update(sdk_index=4), "joint 'left_knee_joint': sdk_index 4 but the G1 drives it on motor 3"),
    (lambda d: d["joints"][3].update(kp=500.0), r"joint 'left_knee_joint': kp 500.0 outside \[0, 300.0\]"),
    (lambda d: d["joints"][0].update(name="left_foot_joint"), "joints\\[0\\] 'left_foot_joint': not a G1 joint"),
    (lambda d: d["joints"][5].pop("kd"), "joint 'left_ankle_roll_joint': kd: expected a number"),
    (lambda d: d["safety"].update(damping_kd=50.0), "safety.damping_kd: 50.0 exceeds the cap"),
])
def test_bad_bundle_fields_are_named(tmp_path: Path, stand_bundle: Path, edit, message: str) -> None:
    import shutil

    b = tmp_path / "b"
    shutil.copytree(stand_bundle, b)
    _rewrite(b, edit)
    with pytest.raises(BundleError, match=message):
        bundle = load_bundle(b)
        Controller(bundle, OnnxPolicy(bundle), SafetyConfig.from_doc(bundle.doc["safety"]))


def test_sdk_order_is_the_urdf_order() -> None:
    assert SDK_JOINT_ORDER == g1.JOINT_NAMES


def test_permuted_joint_list_drives_the_same_motors(tmp_path: Path, stand_bundle: Path) -> None:
    """A policy trained with its joints in another order: same LowCmd per motor, mapped by name."""
    order = list(reversed(g1.JOINT_NAMES))
    perm = make_bundle(tmp_path, order=order)
    doc = yaml.safe_load((perm / "bundle.yaml").read_text())
    assert [j["name"] for j in doc["joints"]] == order and doc["joints"][0]["sdk_index"] == 28
    rng = np.random.default_rng(1)
    q = DEFAULT + rng.uniform(-0.05, 0.05, 29)
    quat = np.array([math.cos(0.05), math.sin(0.05) * 0.6, math.sin(0.05) * 0.8, 0.0])
    cmds = []
    for bundle in (stand_bundle, perm):
        c = controller(bundle)
        _run_to(c, Mode.POLICY, q=q, quat=quat)
        assert c.sm.mode is Mode.POLICY and c.policy_steps == 1
        cmds.append([(m.mode, m.q, m.kp, m.kd) for m in c.lowcmd().motor_cmd])
    assert cmds[0] == cmds[1]
    moved = [i for i in range(29) if abs(cmds[0][i][1] - DEFAULT[i]) > 1e-3]
    assert {SDK_INDEX["left_ankle_pitch_joint"], SDK_INDEX["right_ankle_roll_joint"]} <= set(moved)


# ---------------------------------------------------------------- state machine and safety
def _run_to(c: Controller, mode: Mode, q=DEFAULT, t0: float = 0.0, **kw) -> float:
    """Feed states every 2 ms and press the keys to reach ``mode``; the time reached."""
    t = t0
    c.on_lowstate(lowstate(q, **kw), t)
    c.tick(t)
    if mode is Mode.ZERO_TORQUE:
        return t
    c.on_lowstate(lowstate(q, keys=("start",), **kw), t)
    while c.sm.mode is not Mode.STAND:
        assert c.sm.mode is Mode.RAMP and t < t0 + 5.0, f"stuck in {c.sm.mode}"
        t += 0.002
        c.on_lowstate(lowstate(q, **kw), t)
        c.tick(t)
    if mode is Mode.POLICY:
        c.on_lowstate(lowstate(q, keys=("A",), **kw), t)
        c.tick(t)
    return t


def test_state_machine_runs_zero_torque_ramp_stand_policy_damping(stand_bundle: Path) -> None:
    c = controller(stand_bundle)
    q0 = DEFAULT + 0.2
    t = _run_to(c, Mode.ZERO_TORQUE, q=q0)
    cmd = c.lowcmd()
    assert c.sm.mode is Mode.ZERO_TORQUE and all(m.kp == 0 and m.kd == 0 for m in cmd.motor_cmd)
    assert cmd.mode_machine == 5 and cmd.mode_pr == 0 and cmd.crc == lowcmd_crc(cmd)
    assert all(m.mode == 1 for m in cmd.motor_cmd[:29]) and all(m.mode == 0 for m in cmd.motor_cmd[29:])
    c.on_lowstate(lowstate(q0, keys=("A",)), t)  # A is ignored before the ramp
    assert c.sm.mode is Mode.ZERO_TORQUE
    c.on_lowstate(lowstate(q0, keys=("start",)), t)
    assert c.sm.mode is Mode.RAMP
    c.on_lowstate(lowstate(q0), t + 0.05)
    c.tick(t + 0.05)  # half way: targets halfway between measured and default
    half = np.array([m.q for m in c.lowcmd().motor_cmd[:29]])
    np.testing.assert_allclose(half, q0 + 0.5 * (DEFAULT - q0), atol=1e-5)
    c.on_lowstate(lowstate(DEFAULT), t + 0.11)
    c.tick(t + 0.11)
    assert c.sm.mode is Mode.STAND
    c.on_lowstate(lowstate(DEFAULT, keys=("A",)), t + 0.12)
    assert c.sm.mode is Mode.POLICY
    c.tick(t + 0.12)
    assert c.policy_steps == 1
    c.on_lowstate(lowstate(DEFAULT, keys=("select",)), t + 0.13)
    assert c.sm.mode is Mode.DAMPING and not c.sm.trips
    d = c.lowcmd()
    assert all(m.kp == 0 and m.kd == 8.0 for m in d.motor_cmd[:29])
    assert [x["to"] for x in c.sm.transitions] == ["ramp", "stand", "policy", "damping"]
    c.on_lowstate(lowstate(DEFAULT, keys=("start",)), t + 0.2)  # damping is final
    assert c.sm.mode is Mode.DAMPING


def test_keyboard_events_drive_the_same_transitions(stand_bundle: Path) -> None:
    from stages.deploy.runtime.remote import KEYBOARD

    c = controller(stand_bundle)
    _run_to(c, Mode.ZERO_TORQUE)
    c.event(KEYBOARD["s"], 0.0)
    assert c.sm.mode is Mode.RAMP
    c.event(KEYBOARD["e"], 0.01)
    assert c.sm.mode is Mode.DAMPING and c.sm.trips[0]["cause"] == "e-stop"


def _tripped(c: Controller) -> str:
    assert c.sm.mode is Mode.DAMPING, f"no trip (mode {c.sm.mode})"
    assert all(m.kp == 0 and m.kd > 0 for m in c.lowcmd().motor_cmd[:29])  # damping, never zero gains
    return c.sm.trips[0]["cause"]


def test_watchdog_trips_on_stale_lowstate(stand_bundle: Path) -> None:
    c = controller(stand_bundle, watchdog_s=0.05)
    t = _run_to(c, Mode.POLICY)
    c.tick(t + 0.04)
    assert c.sm.mode is Mode.POLICY
    c.tick(t + 0.06)
    assert "LowState watchdog" in _tripped(c)


def test_tilt_trip(stand_bundle: Path) -> None:
    c = controller(stand_bundle)
    t = _run_to(c, Mode.POLICY)
    a = 1.1 / 2  # 1.1 rad about x
    c.on_lowstate(lowstate(DEFAULT, quat=(math.cos(a), math.sin(a), 0.0, 0.0)), t + 0.002)
    c.tick(t + 0.002)
    assert _tripped(c).startswith("tilt 1.100 rad > 1.0")


def test_joint_limit_trip_names_the_joint(stand_bundle: Path) -> None:
    c = controller(stand_bundle)
    t = _run_to(c, Mode.STAND)
    q = DEFAULT.copy()
    k = g1.JOINT_INDEX["right_knee_joint"]
    q[k] = g1.JOINT_UPPER[k] + 0.1 * (g1.JOINT_UPPER[k] - g1.JOINT_LOWER[k])
    c.on_lowstate(lowstate(q), t + 0.002)
    c.tick(t + 0.002)
    assert _tripped(c).startswith("joint right_knee_joint at")


@pytest.mark.parametrize("where", ["q", "gyro"])
def test_nan_trip(stand_bundle: Path, where: str) -> None:
    c = controller(stand_bundle)
    t = _run_to(c, Mode.POLICY)
    q, gyro = DEFAULT.copy(), [0.0, 0.0, 0.0]
    if where == "q":
        q[7] = np.nan
    else:
        gyro[1] = np.inf
    c.on_lowstate(lowstate(q, gyro=gyro), t + 0.002)
    c.tick(t + 0.002)
    cause = _tripped(c)
    assert cause == ("non-finite joint position in LowState" if where == "q" else "non-finite imu gyroscope in LowState")
    cmd = c.lowcmd()
    assert all(np.isfinite([m.q, m.kd]).all() for m in cmd.motor_cmd)  # no NaN goes out


def test_nan_action_trips(tmp_path: Path) -> None:
    b = make_bundle(tmp_path)
    c = controller(b)
    t = _run_to(c, Mode.STAND)
    c.policy = lambda history, depth=None: np.full(29, np.nan, np.float32)
    c.on_lowstate(lowstate(DEFAULT, keys=("A",)), t)
    c.tick(t)
    assert _tripped(c) == "non-finite policy action"


def test_estop_from_the_remote(stand_bundle: Path) -> None:
    c = controller(stand_bundle)
    t = _run_to(c, Mode.POLICY)
    c.on_lowstate(lowstate(DEFAULT, keys=("B",)), t)
    assert _tripped(c) == "e-stop"


def test_torque_clipping_in_target_space(stand_bundle: Path) -> None:
    c = controller(stand_bundle)
    t = _run_to(c, Mode.STAND)
    q = DEFAULT.copy()
    k = g1.JOINT_INDEX["left_wrist_pitch_joint"]  # effort 5 N m, kp 16.8: 0.3 rad of error is too much
    q[k] -= 0.3
    dq = np.zeros(29)
    dq[k] = -0.5  # moving away: the PD torque at the default target would be 5.6 N m
    c.on_lowstate(lowstate(q, dq), t)
    cmd = c.lowcmd().motor_cmd[k]
    tau = cmd.kp * (cmd.q - q[k]) - cmd.kd * dq[k]
    assert tau == pytest.approx(g1.ACTUATORS.effort_limit[k], rel=1e-5)
    assert cmd.q < DEFAULT[k] - 0.02 and c.safety.counts["torque_clipped"] >= 1
    others = [m.q for i, m in enumerate(c.lowcmd().motor_cmd[:29]) if i != k]
    np.testing.assert_allclose(others, np.delete(DEFAULT, k), atol=1e-6)  # unclipped joints keep their target


def test_action_rate_limit_and_command_envelope(tmp_path: Path) -> None:
    b = make_bundle(tmp_path, kind="fall")  # constant action 3: targets jump 3 x action_scale at once
    c = controller(b, max_target_step=0.1)
    t = _run_to(c, Mode.STAND)
    c.on_lowstate(lowstate(DEFAULT, keys=("A",), sticks=(0.0, 0.0, 0.0, 1.0)), t)
    c.command = np.array([5.0, 1.0, -3.0])
    c.tick(t)
    assert np.abs(c.target - DEFAULT).max() == pytest.approx(0.1)
    assert c.safety.counts["rate_limited"] == 1
    np.testing.assert_allclose(c.safety.clamp_command(c.command), [1.0, 0.3, -1.0])  # train's envelope
    assert c.safety.counts["command_clamped"] >= 1
    assert c.bundle.doc["command"]["source"] == "policy metadata"
    # the remote's sticks at full deflection command the envelope's edge
    np.testing.assert_allclose(c.remote.command, [1.0, 0.0, 0.0])


def test_late_policy_steps_are_counted(stand_bundle: Path) -> None:
    c = controller(stand_bundle)
    t = _run_to(c, Mode.POLICY)
    for k in range(1, 6):  # on time, every 20 ms
        c.on_lowstate(lowstate(DEFAULT), t + 0.02 * k)
        c.tick(t + 0.02 * k)
    assert c.policy_steps == 6 and c.late_steps == 0
    c.on_lowstate(lowstate(DEFAULT), t + 0.02 * 6 + 0.008)  # the tick came 8 ms after the mark
    c.tick(t + 0.02 * 6 + 0.008)
    assert c.policy_steps == 7 and c.late_steps == 1


# ---------------------------------------------------------------- observation parity
@pytest.mark.parametrize("gait_clock", [False, True], ids=["paper_96", "gait_clock_98"])
def test_observation_matches_the_training_env_on_recorded_states(stand_bundle: Path, gait_clock: bool,
                                                                  tmp_path: Path) -> None:
    """Run the training env; rebuild each step's policy history from the MuJoCo state as LowState would carry it
    (with the gait clock: the runtime's clock follows the env's episode clock)."""
    from test_sim_env import _balance_actions, make_env

    env = make_env(1, depth={"enabled": False}, gait={"clock": gait_clock})
    b = load_bundle(make_bundle(tmp_path, gait_clock=True) if gait_clock else stand_bundle)
    assert b.obs_dim == pobs.obs_dim(gait_clock) and (b.gait_period == 0.8 if gait_clock else b.gait_period is None)
    ob = ObservationBuilder(b)
    obs = env.get_observations()
    qpos, qvel = env.backend.state("qpos")[0].double().numpy(), env.backend.state("qvel")[0].double().numpy()
    ob.push(ob.frame(qpos[3:7], qvel[3:6], qpos[7:], qvel[6:], env.command[0].numpy(), np.zeros(29)))
    np.testing.assert_allclose(ob.history.reshape(-1), obs["policy"][0].numpy(), atol=1e-5)
    for step in range(40):
        action = _balance_actions(obs["policy"], env.action_scale, pobs.obs_dim(gait_clock))
        obs, _, dones, _ = env.step(action)
        assert not dones.any()
        qpos = env.backend.state("qpos")[0].double().numpy()
        qvel = env.backend.state("qvel")[0].double().numpy()
        # float32 on the wire, as LowState carries it
        f32 = lambda a: np.asarray(a, np.float32).astype(float)  # noqa: E731
        frame = ob.frame(f32(qpos[3:7]), f32(qvel[3:6]), f32(qpos[7:]), f32(qvel[6:]), env.command[0].numpy(),
                         env.actions[0].numpy())
        ob.push(frame)
        np.testing.assert_allclose(ob.history.reshape(-1), obs["policy"][0].numpy(), atol=2e-5,
                                   err_msg=f"step {step}")
    newest = obs["policy"][0].numpy()[-pobs.obs_dim(gait_clock):]
    assert np.abs(newest[pobs.SLICES["joint_vel"]]).max() > 1e-3  # it moved
    if gait_clock:  # 40 steps of 0.02 s: one full 0.8 s cycle, the phase back at 0
        np.testing.assert_allclose(newest[pobs.slices(True)["gait_phase"]], [0.0, 1.0], atol=1e-5)


def test_depth_processing_matches_training_on_the_same_frames() -> None:
    from shared.sim.config import DepthConfig
    from shared.sim.depth_image import process_depth
    from stages.deploy.runtime.bundle import DepthSpec

    cfg = DepthConfig()
    spec = DepthSpec(cfg.width, cfg.height, cfg.fov_x_deg, cfg.fov_y_deg, cfg.crop_top, cfg.crop_bottom,
                     cfg.crop_left, cfg.crop_right, True, 1.0, cfg.near, cfg.far, 1)
    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[0:cfg.height, 0:cfg.width]
    frames = [1.0 + 0.02 * yy + 0.3 * np.sin(xx / 5.0),  # a slanted floor with ripples
              np.where(xx > 40, 0.6, 2.2) + 0.0 * yy,  # a box edge
              rng.uniform(0.0, 3.5, (cfg.height, cfg.width))]  # out of range both sides
    frames[2][5, 20] = 0.0  # a hole: training's dropout reads it as far
    proc = DepthProcessor(spec)
    for raw in frames:
        raw = raw.astype(np.float32)
        crop = raw[cfg.crop_top:, cfg.crop_left:cfg.width - cfg.crop_right].copy()
        crop[crop <= 0] = cfg.far
        rows, cols = crop.shape
        out = np.empty((1, rows, cols), np.float32)
        process_depth(crop[None], np.zeros((0, 2, 0, 0), np.float32), np.zeros((0, 0, 0), np.float32), 0.0, 0.1,
                      0.0, 0.0, cfg.near, cfg.far, True, np.zeros(1, np.bool_), np.zeros((1, rows, cols), np.float32), out)
        mine = proc(raw)
        assert mine.shape == (1, 18, 32)
        np.testing.assert_allclose(mine, out, atol=2e-6)
    # holes are far, not near
    raw = np.full((cfg.height, cfg.width), 1.0, np.float32)
    raw[30, 30] = np.nan
    assert proc(raw)[0, 12, 14] > proc(np.full_like(raw, 1.0))[0, 12, 14]


def test_reprojection_from_a_native_camera_keeps_the_geometry() -> None:
    """A native 424x240 view of a tilted plane, reprojected into the training camera, matches the plane cast there."""
    from stages.deploy.runtime.bundle import DepthSpec
    from stages.deploy.runtime.depth import pixel_rays

    spec = DepthSpec(64, 36, 89.5, 58.3, 18, 0, 16, 16, True, 1.0, 0.1, 2.5, 1)
    fx = fy = 212.0
    cx, cy = 212.0, 120.0
    h, w = 240, 424
    v, u = np.mgrid[0:h, 0:w]
    xn, yn = (u + 0.5 - cx) / fx, -(v + 0.5 - cy) / fy
    plane = lambda x, y: 1.5 / (1.0 + 0.4 * y)  # noqa: E731  depth of a plane seen at a slant
    native = plane(xn, yn).astype(np.float32)
    got = reproject(native, fx, fy, cx, cy, spec)
    rx, ry = pixel_rays(spec)
    want = plane(rx[None, :], ry[:, None]) + 0.0 * rx[None, :]
    inside = np.abs(rx) < (w / 2 - 1) / fx
    np.testing.assert_allclose(got[:, inside], want[:, inside], rtol=0.02)
    assert (got[:, ~inside] == 0).all()  # outside the native view: holes


def test_runtime_refuses_a_depth_policy_without_a_camera(tmp_path: Path) -> None:
    b = make_bundle(tmp_path, depth=True)
    p = subprocess.run([sys.executable, "-m", "stages.deploy.runtime", str(b)], capture_output=True, text=True,
                       timeout=60, cwd=ROOT)
    assert p.returncode == 4
    assert "the policy needs depth and there is no depth camera" in p.stderr and "refusing to start" in p.stderr


# ---------------------------------------------------------------- DDS and packaging
def test_loopback_config_is_in_force_whatever_the_environment_says(tmp_path: Path) -> None:
    trace = tmp_path / "cdds.log"
    hostile = ("<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"eth0\"/></Interfaces>"
               "<AllowMulticast>true</AllowMulticast></General></Domain></CycloneDDS>")
    code = (f"from stages.deploy.runtime import dds\n"
            f"dp = dds.participant(211, trace_file={str(trace)!r})\n"
            f"import os; print(os.environ['CYCLONEDDS_URI'] == dds.config_in_force(211))\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT,
                       env=dict(os.environ, CYCLONEDDS_URI=hostile))
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "True"
    log = trace.read_text()
    assert "selected interfaces: lo " in log and "ownip: udp/127.0.0.1" in log
    assert "Domain/General/AllowMulticast/#text: false" in log
    assert "Domain/Discovery/Peers/Peer[@Address]: 127.0.0.1" in log
    assert "NetworkInterface[@name]: eth0" not in log
    with pytest.raises(ValueError, match="needs its robot peer"):
        dds.participant(212, interface="eth0")


def test_lowcmd_and_lowstate_cross_loopback_dds() -> None:
    import time

    from stages.deploy.runtime.messages import TOPIC_LOWCMD, LowCmd_

    dp = dds.participant(213)
    w = dds.open_writer(dp, TOPIC_LOWCMD, LowCmd_)
    r = dds.open_reader(dp, TOPIC_LOWCMD, LowCmd_)
    cmd = LowCmd_(mode_machine=5, motor_cmd=[MotorCmd_(mode=1, q=0.25, kp=40.0, kd=2.0) for _ in range(35)])
    cmd.crc = lowcmd_crc(cmd)
    got = None
    for _ in range(100):
        w.write(cmd)
        time.sleep(0.01)
        got = r.take_latest()
        if got is not None:
            break
    assert got is not None and got.crc == cmd.crc == lowcmd_crc(got) and got.motor_cmd[34].q == 0.25
    assert LowCmd_.__idl_typename__ == "unitree_hg.msg.dds_.LowCmd_" and len(cmd.serialize()) == 1004


def test_runtime_imports_without_torch_mujoco_or_pinocchio(stand_bundle: Path) -> None:
    """The robot side: every runtime module, and a full controller step, with those imports made to fail."""
    code = f"""
import sys, importlib.abc
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split('.')[0] in ('torch', 'mujoco', 'pinocchio', 'pin', 'numba', 'shared'):
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
import pkgutil, stages.deploy.runtime as rt
mods = [m.name for m in pkgutil.iter_modules(rt.__path__)]
for m in mods:
    importlib.import_module('stages.deploy.runtime.' + m)
from stages.deploy.runtime.bundle import load_bundle
from stages.deploy.runtime.policy import OnnxPolicy
from stages.deploy.runtime.controller import Controller
b = load_bundle({str(stand_bundle)!r})
c = Controller(b, OnnxPolicy(b))
import numpy as np
c.q, c.dq = b.default_pos.copy(), np.zeros(29)
c.policy_step(0.0)
assert np.isfinite(c.target).all()
print(len(mods), sorted(k for k in sys.modules if k.split('.')[0] in ('torch', 'mujoco', 'pinocchio', 'shared')))
"""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    n, loaded = p.stdout.split(" ", 1)
    assert int(n) >= 12 and loaded.strip() == "[]"


def test_a_gait_reference_bundle_adds_the_cycle_to_the_target_as_the_env_does(tmp_path: Path) -> None:
    """target = default + amplitude x offsets[step mod K] + scale x action, amplitude = |v_xy| / speed (<= 1)."""
    k = np.arange(40)[:, None]
    offsets = 0.2 * np.sin(2 * np.pi * k / 40 + np.linspace(0, 3, 29)[None])  # [40, 29] policy (SDK) order
    c = controller(make_bundle(tmp_path, gait_reference=offsets), max_target_step=10.0)
    b = c.bundle
    np.testing.assert_allclose(b.gait_offsets, offsets, atol=1e-12)
    assert b.gait_period == 0.8 and b.gait_speed == 0.5 and b.stand_threshold == 0.1 and b.obs_dim == 98
    t = _run_to(c, Mode.POLICY)
    for i, (cmd, amp) in enumerate(((np.array([0.25, 0.0, 0.0]), 0.5), (np.array([0.6, 0.8, 0.0]), 1.0),
                                    (np.array([0.05, 0.0, 0.0]), 0.0))):
        t += 0.02
        c.on_lowstate(lowstate(DEFAULT), t)
        c.command = cmd
        c.tick(t)
        steps = c.obs.steps  # the frame just built was number steps - 1: the target is for frame `steps`
        want = b.default_pos + b.action_scale * c.last_action + amp * offsets[steps % 40]
        np.testing.assert_allclose(c.target, want, atol=1e-6, err_msg=str(i))
    # the envelope clamps vy to 0.3 first: |(0.6, 0.3)| = 0.67 > 0.5 -> amplitude 1 (checked above)
    bad = tmp_path / "bad"
    from stages.deploy.bundle_writer import PolicyError

    with pytest.raises(PolicyError, match="reference_cycle: expected \\[40, 29\\]"):
        make_bundle(bad, gait_reference=offsets[:30])
    assert b.stand_amplitude == 0.0  # a policy exported without env.gait.stand_amplitude stands still


def test_a_stand_amplitude_bundle_steps_in_place_under_a_stand_command(tmp_path: Path) -> None:
    """env.gait.stand_amplitude: the amplitude never drops below it, a stand command's included."""
    k = np.arange(40)[:, None]
    offsets = 0.2 * np.sin(2 * np.pi * k / 40 + np.linspace(0, 3, 29)[None])
    root = make_bundle(tmp_path / "step", gait_reference=offsets, stand_amplitude=0.4)
    doc = yaml.safe_load((root / "bundle.yaml").read_text())
    assert doc["observation"]["gait_clock"]["reference"]["stand_amplitude"] == 0.4
    c = controller(root, max_target_step=10.0)
    assert c.bundle.stand_amplitude == 0.4
    t = _run_to(c, Mode.POLICY)
    for i, (cmd, amp) in enumerate(((np.zeros(3), 0.4), (np.array([0.05, 0.0, 0.0]), 0.4),
                                    (np.array([0.1, 0.0, 0.0]), 0.4), (np.array([0.4, 0.0, 0.0]), 0.8))):
        t += 0.02
        c.on_lowstate(lowstate(DEFAULT), t)
        c.command = cmd
        c.tick(t)
        want = c.bundle.default_pos + c.bundle.action_scale * c.last_action + amp * offsets[c.obs.steps % 40]
        np.testing.assert_allclose(c.target, want, atol=1e-6, err_msg=str(i))
    # the same floor in the env's amplitude (shared/sim/gait.py), which the runtime mirrors
    from shared.sim import gait

    cmds = torch.tensor([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.1, 0.0, 0.0], [0.4, 0.0, 0.0]])
    assert torch.allclose(gait.amplitude(cmds, 0.5, 0.1, None, 0.4), torch.tensor([0.4, 0.4, 0.4, 0.8]))
    # a bundle whose amplitude lies outside [0, 1] is refused naming the field
    doc["observation"]["gait_clock"]["reference"]["stand_amplitude"] = 1.5
    (root / "bundle.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(BundleError, match="reference.stand_amplitude: must be in \\[0, 1\\], got 1.5"):
        load_bundle(root, verify=False)


def test_a_policy_with_a_turn_cycle_is_refused_naming_the_field() -> None:
    """env.gait.turn_clips adds a term to the PD target the runtime does not compute: refused, not dropped."""
    from deploy_policies import g1_metadata

    from stages.deploy.bundle_writer import PolicyError, gait_clock

    meta = g1_metadata(gait_clock=True, gait_reference=np.zeros((40, 29)))
    terms = [{"name": n} for n, _ in meta["policy_obs_layout"]]
    assert "reference" in gait_clock(meta, terms)["gait_clock"]  # the same policy without the turn cycle passes
    meta["gait"] |= {"turn_cycle": np.zeros((40, 29)).tolist(), "turn_rate": 0.49, "turn_clips": ["l", "r"]}
    with pytest.raises(PolicyError, match="gait.turn_cycle: .*turn_clips \\['l', 'r'\\].*does not run"):
        gait_clock(meta, terms)


def test_a_policy_that_drives_only_some_joints_is_refused_naming_action_joints(tmp_path: Path) -> None:
    """train's env.action_joints (e.g. the 12 leg joints) gives fewer actions than the runtime maps."""
    import onnx
    from deploy_policies import export_policy

    from stages.deploy.bundle_writer import PolicyError, read_policy

    path = export_policy(tmp_path / "policy.onnx")
    _, meta = read_policy(path)  # train's full layout: action_joints defaults to joint_names
    assert meta.get("action_joints", meta["joint_names"]) == meta["joint_names"]
    proto = onnx.load(str(path))
    p = proto.metadata_props.add()
    p.key, p.value = "action_joints", json.dumps(list(g1.JOINT_NAMES[:12]))
    onnx.save(proto, str(path))
    with pytest.raises(PolicyError, match="action_joints: the policy drives 12 of the 29 joints"):
        read_policy(path)
