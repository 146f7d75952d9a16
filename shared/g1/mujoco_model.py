"""The G1 as a MuJoCo model (MjSpec), built from the URDF, optionally on a terrain heightfield.

Layout of the compiled model:

- free joint ``floating_base`` on ``pelvis``: qpos[0:7] = base xyz + quaternion (w, x, y, z),
  qvel[0:6] = base linear velocity (world frame) + angular velocity (body frame);
  then the 29 hinges in JOINT_NAMES order: qpos[7:36], qvel[6:35];
- 29 position actuators, named like their joints, in the same order: ctrl = joint target (rad),
  kp / kv = ACTUATORS.kp / kd, forcerange = +-ACTUATORS.effort_limit; joint armature set;
- physics: timestep SIM_DT (0.005 s), integrator implicitfast, elliptic friction cones (or pyramidal:
  ``friction_cone``), sparse
  constraint Jacobian, Newton solver capped at 10 iterations / 20 line-search iterations (mjlab's
  G1 settings). Against MuJoCo's defaults (pyramidal, dense, 100/50) the base of tests/test_g1.py's
  balance loop stays within 2 mm over 5 s and a pure-PD fall within 7 mm, while 256 batched envs
  step ~1.45x faster (the constraint solver dominates a step);
- keyframe ``default``: DEFAULT_JOINT_POS at DEFAULT_BASE_HEIGHT (x = y = 0, level), ctrl = the same pose;
- sites: ``imu`` (torso_link, URDF imu_in_torso), ``pelvis_imu`` (pelvis, URDF imu_in_pelvis),
  ``left_foot`` / ``right_foot`` (sole centre, FOOT_SOLE_OFFSET in the ankle-roll frame),
  ``left_hand`` / ``right_hand`` (rubber-hand origin on the wrist-yaw link);
- camera ``depth_camera`` on torso_link at the URDF d435 pose, looking forward-down, fovy 58.3 deg;
- collision: four spheres per foot (the URDF's: r 5 mm, ``left_foot1_collision`` .. ``left_foot4_collision``;
  condim 3, friction FOOT_FRICTION, priority 1 so the foot's friction is the one used) and, with
  ``body_collision``, one primitive fitted by MuJoCo to the URDF collision mesh on each of the
  CONTACT_LINKS (pelvis, torso + head, thighs, shins, forearms, hands: ``<link>_collision``, e.g.
  ``torso_link_collision``, ``head_link_collision``; condim 1), so torso, knee and hand contacts can be
  detected. The links in between (hip pitch/roll, shoulders, wrist roll/pitch) get none: every geom
  is collision-tested against the ground each physics step, and those seldom touch it before a
  neighbour with a primitive (or the torso, which ends an episode) does. Robot geoms are in geom
  group 3 and touch only the ground unless ``self_collision``;
- ground in group 0: a plane ``floor`` at z=0, or with ``terrain`` an hfield geom ``terrain`` whose
  surface height at (x, y) equals ``terrain.height_at(x, y)`` at every grid point (MuJoCo splits each
  cell into two triangles, so inside a cell whose four corners are not coplanar it can differ from the
  bilinear value). Outside the grid there is no ground.
"""

from __future__ import annotations

from functools import lru_cache

import mujoco
import numpy as np

from shared.g1.actuators import ACTUATORS
from shared.g1.description import (
    CAMERA_FOVY_DEG,
    CAMERA_POS,
    CAMERA_RESOLUTION,
    CAMERA_RPY,
    DEFAULT_BASE_HEIGHT,
    DEFAULT_JOINT_POS,
    FOOT_BODIES,
    FOOT_SOLE_OFFSET,
    HAND_BODIES,
    HAND_OFFSETS,
    IMU_POS,
    JOINT_NAMES,
    PELVIS_BODY,
    PELVIS_IMU_POS,
    SIM_DT,
    TORSO_BODY,
)
from shared.g1.names import (
    CAMERA,
    FLOOR_GEOM,
    FOOT_GEOMS,
    FOOT_SITES,
    FREE_JOINT,
    GROUND_GROUP,
    HAND_SITES,
    IMU_SITE,
    KEYFRAME,
    PELVIS_IMU_SITE,
    ROBOT_COLLISION_GROUP,
    TERRAIN_GEOM,
    VISUAL_GROUP,
)
from shared.g1.urdf import mesh_dir, rpy_to_matrix, urdf_path
from shared.heightfield import Heightfield

TERRAIN_BASE_DEPTH = 1.0
"""Thickness (m) of the hfield's solid base below its lowest point."""
FOOT_FRICTION = 0.6
"""Sliding friction of the foot spheres (mjlab's G1 value); randomise via model.geom_friction."""

# Collision filtering: the ground has contype 1 / conaffinity 1; robot geoms have contype 0
# (conaffinity 1), so they touch the ground but never each other. With self-collision they get
# contype 1 too.
_GROUND_BITS = (1, 1)
_ROBOT_BITS = (0, 1)
_ROBOT_SELF_BITS = (1, 1)
CONTACT_LINKS: tuple[str, ...] = (
    PELVIS_BODY, TORSO_BODY, "left_hip_yaw_link", "right_hip_yaw_link", "left_knee_link", "right_knee_link",
    "left_elbow_link", "right_elbow_link", *HAND_BODIES)
"""Links that keep a fitted collision primitive with ``body_collision`` (besides the feet's spheres)."""
# URDF collision meshes that get no primitive: the logo is a thin plate inside the torso, the
# ankle-pitch link a small knuckle between shin and foot.
_SKIP_MESHES = ("logo_link", "left_ankle_pitch_link", "right_ankle_pitch_link")
_BOX_MESHES = ("torso_link_rev_1_0", "pelvis_contour_link")
_MESH_GEOM_NAMES = {"torso_link_rev_1_0": "torso_link", "pelvis_contour_link": "pelvis"}
# MuJoCo's camera looks along -z with y up; the URDF camera frame looks along x with z up.
_CAM_FROM_LINK = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def _urdf_spec() -> mujoco.MjSpec:
    """The URDF as an MjSpec, meshes resolved against the example-robot-data mesh folder."""
    spec = mujoco.MjSpec.from_file(str(urdf_path()))
    spec.strippath = True  # the URDF uses package:// paths
    spec.meshdir = str(mesh_dir())
    return spec


def _geom_name(meshname: str) -> str:
    """Collision geom name for a URDF mesh: the link it belongs to + "_collision"."""
    return _MESH_GEOM_NAMES.get(meshname, meshname) + "_collision"


@lru_cache(maxsize=1)
def _fitted_primitives() -> tuple[tuple[str, str, int, tuple[float, ...], tuple[float, ...], tuple[float, ...]], ...]:
    """(body, geom name, type, size, pos, quat) of primitives MuJoCo fits to the URDF collision meshes.

    Fitting needs the meshes loaded (~0.25 s), so it runs once per process; models are then
    built without meshes.
    """
    spec = _urdf_spec()
    for g in list(spec.geoms):
        if g.type != mujoco.mjtGeom.mjGEOM_MESH:
            if g.parent.name not in FOOT_BODIES:
                g.name = g.parent.name + "_collision"  # the URDF's shoulder cylinders
            continue
        if g.meshname in _SKIP_MESHES:
            spec.delete(g)
            continue
        g.name = _geom_name(g.meshname)
        # A primitive type with a mesh makes the compiler fit it to the mesh (equivalent inertia box).
        g.type = mujoco.mjtGeom.mjGEOM_BOX if g.meshname in _BOX_MESHES else mujoco.mjtGeom.mjGEOM_CAPSULE
    spec.body(PELVIS_BODY).add_freejoint(name=FREE_JOINT)
    model = spec.compile()
    out = []
    for i in range(model.ngeom):
        name = model.geom(i).name
        if not name.endswith("_collision"):
            continue
        out.append((model.body(model.geom_bodyid[i]).name, name, int(model.geom_type[i]),
                    tuple(model.geom_size[i]), tuple(model.geom_pos[i]), tuple(model.geom_quat[i])))
    return tuple(out)


def _mat_to_quat(mat: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(mat, dtype=np.float64).ravel())
    return quat


def _set_bits(geom: mujoco.MjsGeom, bits: tuple[int, int]) -> None:
    geom.contype, geom.conaffinity = bits


def _add_robot_collision(spec: mujoco.MjSpec, *, self_collision: bool, body_collision: bool) -> None:
    """Replace the URDF collision geoms by foot spheres and (optionally) fitted body primitives."""
    bits = _ROBOT_SELF_BITS if self_collision else _ROBOT_BITS
    feet_seen = {b: 0 for b in FOOT_BODIES}
    for g in list(spec.geoms):
        body = g.parent.name
        if g.type == mujoco.mjtGeom.mjGEOM_SPHERE and body in feet_seen:
            side = FOOT_BODIES.index(body)
            g.name = FOOT_GEOMS[side][feet_seen[body]]
            feet_seen[body] += 1
            g.condim, g.priority = 3, 1
            g.friction = [FOOT_FRICTION, 0.005, 0.0001]
            g.group = ROBOT_COLLISION_GROUP
            g.rgba = [0.9, 0.3, 0.2, 1.0]
            _set_bits(g, bits)
        elif g.contype or g.conaffinity:
            spec.delete(g)  # URDF collision meshes (and the shoulder cylinders): replaced below
    if any(n != 4 for n in feet_seen.values()):
        raise ValueError(f"{urdf_path()}: expected 4 foot spheres per foot, got {feet_seen}")
    if not body_collision:
        return
    for body, name, gtype, size, pos, quat in _fitted_primitives():
        if body not in CONTACT_LINKS:
            continue
        g = spec.body(body).add_geom(name=name, type=mujoco.mjtGeom(gtype), size=list(size), pos=list(pos),
                                     quat=list(quat), condim=1, group=ROBOT_COLLISION_GROUP,
                                     rgba=[0.5, 0.6, 0.8, 0.5], density=0.0)
        _set_bits(g, bits)


def _add_ground(spec: mujoco.MjSpec, terrain: Heightfield | None) -> None:
    """A plane ``floor`` at z=0, or the terrain heightfield as geom ``terrain``."""
    common = dict(group=GROUND_GROUP, condim=3, rgba=[0.55, 0.55, 0.5, 1.0], friction=[1.0, 0.005, 0.0001])
    if terrain is None:
        g = spec.worldbody.add_geom(name=FLOOR_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                                    **common)
        _set_bits(g, _GROUND_BITS)
        return
    heights = terrain.heights.astype(np.float64)  # [ny, nx]; row j is y, as in a MuJoCo hfield
    ny, nx = heights.shape
    low, high = float(heights.min()), float(heights.max())
    # MuJoCo: surface z = geom z + data * size[2] with data normalised to [0, 1] (it renormalises
    # itself), so put the geom at the lowest point; a flat field keeps a tiny positive range.
    span = high - low
    data = (heights - low) / span if span > 0 else np.zeros_like(heights)
    sx, sy = terrain.size_xy
    cx, cy = terrain.center_xy
    spec.add_hfield(name=TERRAIN_GEOM, nrow=ny, ncol=nx,
                    size=[sx / 2, sy / 2, span if span > 0 else 1e-3, TERRAIN_BASE_DEPTH],
                    userdata=data.astype(np.float32).ravel())
    g = spec.worldbody.add_geom(name=TERRAIN_GEOM, type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname=TERRAIN_GEOM,
                                pos=[cx, cy, low], **common)
    _set_bits(g, _GROUND_BITS)


def _add_actuation(spec: mujoco.MjSpec) -> None:
    """Joint armature and torque limits, then one position actuator per joint in JOINT_NAMES order."""
    for i, name in enumerate(JOINT_NAMES):
        joint = spec.joint(name)
        effort = float(ACTUATORS.effort_limit[i])
        joint.armature = float(ACTUATORS.armature[i])
        joint.actfrcrange = [-effort, effort]
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=float(ACTUATORS.kp[i]), kv=float(ACTUATORS.kd[i]))
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-effort, effort]


def _add_frames(spec: mujoco.MjSpec) -> None:
    """IMU, foot and hand sites, and the depth camera."""
    torso, pelvis = spec.body(TORSO_BODY), spec.body(PELVIS_BODY)
    torso.add_site(name=IMU_SITE, pos=list(IMU_POS), size=[0.01, 0, 0], group=4)
    pelvis.add_site(name=PELVIS_IMU_SITE, pos=list(PELVIS_IMU_POS), size=[0.01, 0, 0], group=4)
    for site, body in zip(FOOT_SITES, FOOT_BODIES, strict=True):
        spec.body(body).add_site(name=site, pos=list(FOOT_SOLE_OFFSET), size=[0.01, 0, 0], group=4)
    for site, body, offset in zip(HAND_SITES, HAND_BODIES, HAND_OFFSETS, strict=True):
        spec.body(body).add_site(name=site, pos=list(offset), size=[0.01, 0, 0], group=4)
    cam_quat = _mat_to_quat(rpy_to_matrix(CAMERA_RPY) @ _CAM_FROM_LINK)
    torso.add_camera(name=CAMERA, pos=list(CAMERA_POS), quat=list(cam_quat), fovy=CAMERA_FOVY_DEG,
                     resolution=list(CAMERA_RESOLUTION))


def _check_terrain(terrain: object) -> None:
    if terrain is not None and not isinstance(terrain, Heightfield):
        raise TypeError(f"terrain: expected a shared.heightfield.Heightfield or None, got {type(terrain).__name__}")


@lru_cache(maxsize=2)
def _self_contact_excludes(body_collision: bool) -> tuple[tuple[str, str], ...]:
    """Body pairs whose primitives already touch in the default pose; excluded so they don't fight forever."""
    spec = _build(None, self_collision=True, body_collision=body_collision, visual=False, excludes=())
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(KEYFRAME).id)
    data.qpos[2] += 1.0  # off the ground: only robot-robot contacts remain
    mujoco.mj_forward(model, data)
    pairs = set()
    for c in data.contact[: data.ncon]:
        b1, b2 = (model.body(model.geom_bodyid[g]).name for g in (c.geom1, c.geom2))
        pairs.add(tuple(sorted((b1, b2))))
    return tuple(sorted(pairs))


FRICTION_CONES = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC, "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}
"""``friction_cone`` name -> MuJoCo's opt.cone."""


def _build(terrain: Heightfield | None, *, self_collision: bool, body_collision: bool, visual: bool,
           excludes: tuple[tuple[str, str], ...], friction_cone: str = "elliptic") -> mujoco.MjSpec:
    if visual:
        # The URDF importer drops visuals at parse time unless told otherwise inside the URDF.
        text = urdf_path().read_text()
        tag = f'<mujoco><compiler meshdir="{mesh_dir()}" strippath="true" discardvisual="false"/></mujoco>'
        start = text.find("<robot")
        end = text.find(">", start) + 1
        if start < 0 or end == 0:
            raise ValueError(f"{urdf_path()}: no <robot> element")
        spec = mujoco.MjSpec.from_string(text[:end] + tag + text[end:])
    else:
        spec = _urdf_spec()
    spec.modelname = "g1_29dof"
    spec.body(PELVIS_BODY).add_freejoint(name=FREE_JOINT)
    _add_robot_collision(spec, self_collision=self_collision, body_collision=body_collision)
    for g in list(spec.geoms):
        if g.type == mujoco.mjtGeom.mjGEOM_MESH:
            g.group, g.contype, g.conaffinity = VISUAL_GROUP, 0, 0
    if not visual:
        for mesh in list(spec.meshes):
            spec.delete(mesh)
    for b1, b2 in excludes:
        spec.add_exclude(bodyname1=b1, bodyname2=b2)
    _add_actuation(spec)
    _add_frames(spec)
    _add_ground(spec, terrain)
    spec.worldbody.add_light(name="sun", pos=[0, 0, 10], dir=[0.3, 0.2, -1],
                             type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    spec.option.timestep = SIM_DT
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # Speed without a visible change in the dynamics (module docstring): a contact Jacobian row
    # touches ~12 of the 35 dofs, and a standing or walking step converges in 1-4 iterations anyway.
    # The exact (elliptic) cone by default: the pyramid makes a walking G1's step ~23% cheaper under
    # Newton, but the cpu teacher trained on it walked far worse (EnvConfig.friction_cone).
    spec.option.cone = FRICTION_CONES[friction_cone]
    spec.option.jacobian = mujoco.mjtJacobian.mjJAC_SPARSE
    spec.option.iterations = 10
    spec.option.ls_iterations = 20
    qpos = np.concatenate([[0.0, 0.0, DEFAULT_BASE_HEIGHT, 1.0, 0.0, 0.0, 0.0], DEFAULT_JOINT_POS])
    spec.add_key(name=KEYFRAME, qpos=qpos.tolist(), ctrl=DEFAULT_JOINT_POS.tolist())
    return spec


def build_mujoco_spec(terrain: Heightfield | None = None, *, self_collision: bool = False,
                      body_collision: bool = True, visual: bool = False,
                      friction_cone: str = "elliptic") -> mujoco.MjSpec:
    """A fresh, uncompiled G1 MjSpec (layout in the module docstring).

    ``terrain``: heightfield to stand on (else a plane ``floor``); ``self_collision``: let robot geoms
    touch each other (pairs already touching in the default pose are excluded); ``body_collision``:
    keep fitted primitives on the links besides the feet; ``visual``: keep the URDF visual meshes in
    geom group 2 (loading them adds ~0.3 s); ``friction_cone``: ``elliptic`` (the exact Coulomb cone)
    or ``pyramidal`` (MuJoCo's default: 4 edges per foot contact, a cheaper Newton step).
    """
    if friction_cone not in FRICTION_CONES:
        raise ValueError(f"friction_cone: {friction_cone!r} is not one of {sorted(FRICTION_CONES)}")
    _check_terrain(terrain)
    excludes = _self_contact_excludes(body_collision) if self_collision else ()
    return _build(terrain, self_collision=self_collision, body_collision=body_collision, visual=visual,
                  excludes=excludes, friction_cone=friction_cone)


def build_mujoco_model(terrain: Heightfield | None = None, *, self_collision: bool = False,
                       body_collision: bool = True, visual: bool = False) -> mujoco.MjModel:
    """``build_mujoco_spec(...)`` compiled to an MjModel."""
    spec = build_mujoco_spec(terrain, self_collision=self_collision, body_collision=body_collision,
                             visual=visual)
    return spec.compile()
