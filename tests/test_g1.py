"""The shared G1 model: joint order, actuator derivation, mass, standing, FK agreement, terrain."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from shared import g1
from shared.g1.actuators import MOTORS, motor_for_joint
from shared.g1.urdf import find_urdf
from shared.heightfield import Heightfield

# FACTS §1: joint order of the URDF = Unitree SDK motor order 0..28.
_LEG = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
_ARM = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll", "wrist_pitch", "wrist_yaw")
SDK_ORDER = tuple(
    [f"left_{j}_joint" for j in _LEG] + [f"right_{j}_joint" for j in _LEG]
    + ["waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint"]
    + [f"left_{j}_joint" for j in _ARM] + [f"right_{j}_joint" for j in _ARM])

# FACTS §1 table: motor -> (armature, Kp, Kd, effort), rounded as printed there.
FACTS_TABLE = {
    "7520-14": (0.0102, 40.2, 2.56, 88),
    "7520-22": (0.0251, 99.1, 6.31, 139),
    "2x5020": (0.0072, 28.5, 1.81, 50),
    "5020": (0.0036, 14.3, 0.91, 25),
    "4010": (0.00425, 16.8, 1.07, 5),
}


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return g1.build_mujoco_model()


@pytest.fixture(scope="module")
def pin_model() -> pin.Model:
    return g1.build_pinocchio_model()


def test_joint_names_agree_everywhere(model, pin_model):
    assert g1.NUM_JOINTS == 29
    assert g1.JOINT_NAMES == SDK_ORDER
    assert g1.JOINT_NAMES == g1.description.URDF.actuated
    assert tuple(pin_model.names[2:]) == g1.JOINT_NAMES
    assert (pin_model.nq, pin_model.nv) == (36, 35)
    assert g1.ACTUATORS.joint_names == g1.JOINT_NAMES
    # MuJoCo: free joint first, then the hinges at qpos 7.. / qvel 6.., actuators in the same order.
    assert model.joint(0).name == g1.FREE_JOINT and model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert (model.nq, model.nv, model.nu) == (36, 35, 29)
    for i, name in enumerate(g1.JOINT_NAMES):
        jid = model.joint(name).id
        assert jid == i + 1
        assert model.jnt_qposadr[jid] == 7 + i and model.jnt_dofadr[jid] == 6 + i
        assert model.actuator(i).name == name
        assert model.actuator_trnid[i, 0] == jid
    np.testing.assert_allclose(model.jnt_range[1:, 0], g1.JOINT_LOWER)
    np.testing.assert_allclose(model.jnt_range[1:, 1], g1.JOINT_UPPER)
    np.testing.assert_allclose(pin_model.lowerPositionLimit[7:], g1.JOINT_LOWER)
    assert np.all(g1.SOFT_JOINT_LOWER > g1.JOINT_LOWER) and np.all(g1.SOFT_JOINT_UPPER < g1.JOINT_UPPER)
    np.testing.assert_allclose(g1.SOFT_JOINT_UPPER - g1.SOFT_JOINT_LOWER, 0.9 * (g1.JOINT_UPPER - g1.JOINT_LOWER))


def test_actuator_table_is_derived_and_matches_facts(model):
    a = g1.ACTUATORS
    w = 2 * math.pi * 10
    np.testing.assert_allclose(a.kp, a.armature * w**2, rtol=1e-12)
    np.testing.assert_allclose(a.kd, 2 * 2.0 * a.armature * w, rtol=1e-12)
    np.testing.assert_allclose(a.action_scale, 0.25 * a.effort_limit / a.kp, rtol=1e-12)
    for i, name in enumerate(g1.JOINT_NAMES):
        arm, kp, kd, effort = FACTS_TABLE[a.motor[i]]
        assert abs(a.armature[i] - arm) <= 5e-5 * max(1, arm / 0.01), name
        assert abs(a.kp[i] - kp) <= 0.05 + 1e-9, (name, a.kp[i])
        assert abs(a.kd[i] - kd) <= 0.005 + 1e-9, (name, a.kd[i])
        # torque limit: Unitree's URDF joint limit, never above the motor class' peak
        assert a.effort_limit[i] == g1.URDF_EFFORT_LIMIT[i] <= effort, name
    i = a.index("left_knee_joint")
    assert a.motor[i] == "7520-22" and round(a.kp[i], 1) == 99.1 and round(a.kd[i], 2) == 6.31
    assert a.motor[a.index("waist_roll_joint")] == "2x5020" and a.motor[a.index("waist_yaw_joint")] == "7520-14"
    assert MOTORS["2x5020"].armature == pytest.approx(2 * MOTORS["5020"].armature)
    for j in ("left_ankle_pitch_joint", "right_ankle_roll_joint", "waist_roll_joint", "waist_pitch_joint"):
        assert a.effort_limit[a.index(j)] == 35.0, j      # the linkage joints: 35 N*m, not 2 x 25
    # The compiled model carries the same numbers.
    np.testing.assert_allclose(model.actuator_gainprm[:, 0], a.kp)
    np.testing.assert_allclose(model.actuator_biasprm[:, 1], -a.kp)
    np.testing.assert_allclose(model.actuator_biasprm[:, 2], -a.kd)
    np.testing.assert_allclose(model.actuator_forcerange, np.stack([-a.effort_limit, a.effort_limit], 1))
    np.testing.assert_allclose(model.dof_armature[6:], a.armature)
    assert not model.actuator_ctrllimited.any()
    with pytest.raises(KeyError, match="left_tail_joint"):
        motor_for_joint("left_tail_joint")
    with pytest.raises(ValueError, match="kp"):
        g1.ActuatorTable(a.joint_names, a.motor, a.armature, a.kp[:3], a.kd, a.effort_limit, a.action_scale)


def test_total_mass(model, pin_model):
    assert pin.computeTotalMass(pin_model) == pytest.approx(33.34, abs=0.01)
    assert float(model.body_mass.sum()) == pytest.approx(33.34, abs=0.01)
    assert float(model.body_mass.sum()) == pytest.approx(sum(g1.description.URDF.link_mass.values()), abs=1e-9)


def test_model_options_and_frames(model):
    assert model.opt.timestep == g1.SIM_DT == 0.005
    assert g1.CONTROL_DT == pytest.approx(g1.SIM_DT * g1.DECIMATION) and g1.DECIMATION == 4
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    torso = model.body(g1.TORSO_BODY).id
    assert model.site_bodyid[model.site(g1.IMU_SITE).id] == torso
    cam = model.camera(g1.CAMERA)
    assert model.cam_bodyid[cam.id] == torso and model.cam_fovy[cam.id] == pytest.approx(58.3)
    for side, foot in enumerate(g1.FOOT_BODIES):
        assert model.site_bodyid[model.site(g1.FOOT_SITES[side]).id] == model.body(foot).id
        assert [model.geom_bodyid[model.geom(n).id] for n in g1.FOOT_GEOMS[side]] == [model.body(foot).id] * 4
        ids = [model.geom(n).id for n in g1.FOOT_GEOMS[side]]
        np.testing.assert_allclose(model.geom_pos[ids], g1.FOOT_SPHERE_CENTERS)
        np.testing.assert_allclose(model.geom_size[ids, 0], g1.FOOT_SPHERE_RADIUS)
        np.testing.assert_allclose(model.site_pos[model.site(g1.FOOT_SITES[side]).id], g1.FOOT_SOLE_OFFSET)
    assert model.geom(g1.FLOOR_GEOM).type == mujoco.mjtGeom.mjGEOM_PLANE
    assert model.geom("torso_link_collision").bodyid == torso
    # A fresh spec every call.
    assert g1.build_mujoco_spec() is not g1.build_mujoco_spec()


def test_collision_geoms_and_solver_options(model):
    from shared.g1.mujoco_model import CONTACT_LINKS

    colliding = [i for i in range(model.ngeom) if model.geom_conaffinity[i] and model.geom_bodyid[i] > 0]
    bodies = {model.body(model.geom_bodyid[i]).name for i in colliding}
    assert bodies == set(CONTACT_LINKS) | set(g1.FOOT_BODIES)
    assert len(colliding) == len(CONTACT_LINKS) + 1 + 8  # torso_link also carries the head capsule
    assert not any(model.geom_contype[i] for i in colliding)  # robot geoms touch the ground, not each other
    assert {g1.PELVIS_BODY, g1.TORSO_BODY, *g1.HAND_BODIES, "left_knee_link"} <= bodies
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and model.opt.jacobian == mujoco.mjtJacobian.mjJAC_SPARSE
    assert (model.opt.iterations, model.opt.ls_iterations) == (10, 20)
    feet_only = g1.build_mujoco_model(body_collision=False)
    assert feet_only.ngeom == 1 + 8


def test_default_keyframe_feet_touch_ground(model):
    assert 0.7 < g1.DEFAULT_BASE_HEIGHT < 0.8
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(g1.KEYFRAME).id)
    np.testing.assert_allclose(data.qpos[7:], g1.DEFAULT_JOINT_POS)
    np.testing.assert_allclose(data.ctrl, g1.DEFAULT_JOINT_POS)
    assert data.qpos[2] == pytest.approx(g1.DEFAULT_BASE_HEIGHT)
    mujoco.mj_kinematics(model, data)
    ids = [model.geom(n).id for foot in g1.FOOT_GEOMS for n in foot]
    bottoms = data.geom_xpos[ids, 2] - model.geom_size[ids, 0]
    assert bottoms.min() == pytest.approx(0.0, abs=1e-9)
    assert bottoms.max() < 0.005  # feet nearly flat in the default pose


def _stand(model: mujoco.MjModel, seconds: float) -> dict[str, float]:
    """Hold the default pose with the model's PD actuators, plus an ankle/hip posture loop.

    The derived 10 Hz gains alone cannot balance the body over the ankles (2 ankles x 28.5 N*m/rad
    against m*g*h ~ 206 N*m/rad), so the targets get a small balance feedback: ankle pitch/roll
    targets follow the lean of the centre of mass over the feet, hip pitch targets level the pelvis.
    """
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(g1.KEYFRAME).id)
    mujoco.mj_forward(model, data)
    j = g1.JOINT_INDEX
    ankle_pitch = [j["left_ankle_pitch_joint"], j["right_ankle_pitch_joint"]]
    ankle_roll = [j["left_ankle_roll_joint"], j["right_ankle_roll_joint"]]
    hip_pitch = [j["left_hip_pitch_joint"], j["right_hip_pitch_joint"]]
    feet = [model.body(b).id for b in g1.FOOT_BODIES]
    pelvis = model.body(g1.PELVIS_BODY).id
    allowed = {model.geom(n).id for foot in g1.FOOT_GEOMS for n in foot}

    def lean() -> np.ndarray:
        com, ankles = data.subtree_com[pelvis], data.xpos[feet].mean(0)
        return np.arctan2(com[:2] - ankles[:2], com[2] - ankles[2])  # [2] forward, left

    lean0 = lean()
    out = {"min_z": np.inf, "max_z": -np.inf, "max_tilt": 0.0, "bad_contacts": 0}
    for step in range(int(round(seconds / model.opt.timestep))):
        if step % g1.DECIMATION == 0:
            gravity = data.xmat[pelvis].reshape(3, 3).T @ np.array([0.0, 0.0, -1.0])
            pelvis_pitch = math.atan2(gravity[0], -gravity[2])
            dlean = lean() - lean0
            ctrl = g1.DEFAULT_JOINT_POS.copy()
            ctrl[ankle_pitch] += 8.0 * dlean[0]
            ctrl[ankle_roll] -= 8.0 * dlean[1]
            ctrl[hip_pitch] += 2.0 * pelvis_pitch
            data.ctrl[:] = ctrl
        mujoco.mj_step(model, data)
        out["min_z"] = min(out["min_z"], data.qpos[2])
        out["max_z"] = max(out["max_z"], data.qpos[2])
        out["max_tilt"] = max(out["max_tilt"], 2 * math.acos(min(1.0, abs(data.qpos[3]))))
        out["bad_contacts"] += sum(1 for c in data.contact[: data.ncon]
                                   if c.geom1 not in allowed and c.geom2 not in allowed)
    out["drift"] = float(np.linalg.norm(data.qpos[:2]))
    return out


def test_pd_holds_default_pose_standing_5s(model):
    r = _stand(model, 5.0)
    assert r["min_z"] > g1.DEFAULT_BASE_HEIGHT - 0.04, r
    assert r["max_z"] < g1.DEFAULT_BASE_HEIGHT + 0.01, r
    assert r["max_tilt"] < 0.1, r
    assert r["drift"] < 0.05, r
    assert r["bad_contacts"] == 0, r


def test_pinocchio_and_mujoco_fk_agree(model, pin_model):
    rng = np.random.default_rng(0)
    pdata, mdata = pin_model.createData(), mujoco.MjData(model)
    for _ in range(5):
        quat_wxyz = rng.normal(size=4)
        quat_wxyz /= np.linalg.norm(quat_wxyz)
        qpos = np.concatenate([rng.uniform(-1, 1, 3), quat_wxyz,
                               rng.uniform(g1.SOFT_JOINT_LOWER, g1.SOFT_JOINT_UPPER)])
        q = g1.mujoco_qpos_to_pinocchio(qpos)
        np.testing.assert_array_equal(g1.pinocchio_q_to_mujoco(q), qpos)
        pin.forwardKinematics(pin_model, pdata, q)
        pin.updateFramePlacements(pin_model, pdata)
        mdata.qpos[:] = qpos
        mujoco.mj_kinematics(model, mdata)
        mujoco.mj_camlight(model, mdata)

        def frame(name: str) -> pin.SE3:
            return pdata.oMf[pin_model.getFrameId(name)]

        for body in (*g1.FOOT_BODIES, *g1.HAND_BODIES, g1.TORSO_BODY):
            bid = model.body(body).id
            assert np.abs(frame(body).translation - mdata.xpos[bid]).max() < 1e-3, body
            assert np.abs(frame(body).rotation - mdata.xmat[bid].reshape(3, 3)).max() < 1e-6, body
        pairs = list(zip(g1.FOOT_SITES, g1.FOOT_FRAMES, strict=True)) + list(
            zip(g1.HAND_SITES, g1.HAND_FRAMES, strict=True)) + [(g1.IMU_SITE, "imu_in_torso")]
        for site, pframe in pairs:
            assert np.abs(frame(pframe).translation - mdata.site_xpos[model.site(site).id]).max() < 1e-3, site
        # Camera: at the URDF d435 frame, looking along its x axis with its z axis up in the image.
        cam, d435 = model.camera(g1.CAMERA).id, frame("d435_link")
        cam_axes = mdata.cam_xmat[cam].reshape(3, 3)
        assert np.abs(mdata.cam_xpos[cam] - d435.translation).max() < 1e-3
        np.testing.assert_allclose(-cam_axes[:, 2], d435.rotation[:, 0], atol=1e-6)
        np.testing.assert_allclose(cam_axes[:, 1], d435.rotation[:, 2], atol=1e-6)


def test_camera_looks_forward_down(model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    view = -data.cam_xmat[model.camera(g1.CAMERA).id].reshape(3, 3)[:, 2]
    assert view[0] > 0.5 and view[2] < -0.5 and abs(view[1]) < 1e-6


def _ray_heights(model: mujoco.MjModel, xy: np.ndarray, z0: float) -> tuple[np.ndarray, np.ndarray]:
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geomid = np.zeros(1, np.int32)
    heights, hits = np.empty(len(xy)), np.empty(len(xy), np.int64)
    for k, (x, y) in enumerate(xy):
        dist = mujoco.mj_ray(model, data, np.array([x, y, z0]), np.array([0.0, 0.0, -1.0]),
                             np.array([1, 0, 0, 0, 0, 0], np.uint8), 1, -1, geomid)
        heights[k], hits[k] = z0 - dist, geomid[0]
    return heights, hits


def test_terrain_heightfield_matches_height_at():
    # Non-square, off-centre, with a raised step, a pit (negative heights) and a ramp.
    nx, ny, res = 41, 27, 0.1
    origin = (-1.3, 0.7)
    xs = origin[0] + np.arange(nx) * res
    ys = origin[1] + np.arange(ny) * res
    X, Y = np.meshgrid(xs, ys)  # [ny, nx]
    h = np.full((ny, nx), 0.05)
    h[:, 14:24] = 0.05 + 0.02 * np.arange(1, 11)       # ramp along x (x 0.1 .. 1.0)
    h[:, 24:] = 0.30                                   # then a step up (x >= 1.1)
    h[8:, 6:11] = -0.45                                # pit: x -0.7 .. -0.3, y >= 1.5
    terrain = Heightfield(h.astype(np.float32), res, origin)
    model = g1.build_mujoco_model(terrain)
    tid = model.geom(g1.TERRAIN_GEOM).id
    assert model.geom_type[tid] == mujoco.mjtGeom.mjGEOM_HFIELD
    with pytest.raises(KeyError):
        model.geom(g1.FLOOR_GEOM)

    rng = np.random.default_rng(1)
    # Every 3rd grid point, including the pit and step, plus random points in cells MuJoCo's two
    # triangles represent exactly (corners coplanar, so bilinear = piecewise linear).
    grid = np.stack([X[::3, ::3].ravel(), Y[::3, ::3].ravel()], 1)
    hh = terrain.heights.astype(np.float64)
    planar = np.abs(hh[:-1, :-1] + hh[1:, 1:] - hh[:-1, 1:] - hh[1:, :-1]) < 1e-6  # [ny-1, nx-1]
    cj, ci = np.nonzero(planar)
    pick = rng.choice(len(cj), 300)
    inside = np.stack([xs[ci[pick]] + rng.uniform(0.01, 0.99, 300) * res,
                       ys[cj[pick]] + rng.uniform(0.01, 0.99, 300) * res], 1)
    xy = np.concatenate([grid, inside])
    got, hits = _ray_heights(model, xy, z0=2.0)
    assert np.all(hits == tid)
    np.testing.assert_allclose(got, terrain.height_at(xy[:, 0], xy[:, 1]), atol=1e-5)
    pit = (xy[:, 0] > -0.699) & (xy[:, 0] < -0.301) & (xy[:, 1] > 1.501)
    assert pit.sum() > 5 and np.allclose(got[pit], -0.45, atol=1e-5)
    top = xy[:, 0] > 1.101
    assert top.sum() > 5 and np.allclose(got[top], 0.30, atol=1e-5)


@pytest.mark.parametrize("level", [0.0, -0.5, 0.2])
def test_flat_terrain_at_any_level(level):
    terrain = Heightfield.flat(size=4.0, resolution=0.2, height=level)
    model = g1.build_mujoco_model(terrain)
    xy = np.array([[0.0, 0.0], [1.9, -1.9], [-1.3, 0.7]])
    got, hits = _ray_heights(model, xy, z0=3.0)
    assert np.all(hits == model.geom(g1.TERRAIN_GEOM).id)
    np.testing.assert_allclose(got, level, atol=1e-6)


def test_bad_terrain_argument_is_a_clear_error():
    with pytest.raises(TypeError, match="terrain: expected a shared.heightfield.Heightfield"):
        g1.build_mujoco_model("flat")
    with pytest.raises(TypeError, match="got ndarray"):
        g1.build_mujoco_spec(np.zeros((4, 4)))


def test_missing_urdf_names_where_it_looked(tmp_path):
    with pytest.raises(FileNotFoundError, match="g1_29dof_rev_1_0.urdf") as err:
        find_urdf([tmp_path])
    assert str(tmp_path) in str(err.value)
    assert g1.urdf_path().is_file() and g1.urdf_path().name == "g1_29dof_rev_1_0.urdf"


def test_joint_array_rejects_unknown_names():
    assert g1.joint_array({"left_knee_joint": 1.0})[g1.JOINT_INDEX["left_knee_joint"]] == 1.0
    with pytest.raises(KeyError, match="left_knee"):
        g1.joint_array({"left_knee": 1.0})
    with pytest.raises(ValueError):
        g1.DEFAULT_JOINT_POS[0] = 1.0  # shared constants are read-only


def test_self_collision_is_off_by_default_and_can_be_turned_on(model):
    crossed = g1.DEFAULT_JOINT_POS.copy()
    crossed[g1.JOINT_INDEX["left_hip_roll_joint"]] = -0.5   # legs swing into each other
    crossed[g1.JOINT_INDEX["right_hip_roll_joint"]] = 0.5

    def robot_contacts(m: mujoco.MjModel) -> int:
        data = mujoco.MjData(m)
        data.qpos[:] = np.concatenate([[0, 0, 2.0, 1, 0, 0, 0], crossed])  # in the air
        mujoco.mj_forward(m, data)
        return data.ncon

    assert robot_contacts(model) == 0
    assert robot_contacts(g1.build_mujoco_model(self_collision=True)) > 0


def test_visual_meshes_are_optional_and_never_collide(model):
    visual = g1.build_mujoco_model(visual=True)
    assert model.nmesh == 0 and visual.nmesh > 20
    meshes = visual.geom_type == mujoco.mjtGeom.mjGEOM_MESH
    assert np.all(visual.geom_group[meshes] == g1.VISUAL_GROUP)
    assert not visual.geom_contype[meshes].any() and not visual.geom_conaffinity[meshes].any()
    assert (visual.nbody, visual.nu) == (model.nbody, model.nu)
    assert float(visual.body_mass.sum()) == pytest.approx(float(model.body_mass.sum()))
