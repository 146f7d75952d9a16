"""Locate and parse the Unitree G1 URDF that example-robot-data ships.

Only the standard library and numpy are used here, so the robot constants can be
imported without MuJoCo or Pinocchio.
"""

from __future__ import annotations

import importlib.metadata
import sys
import sysconfig
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

URDF_NAME = "g1_29dof_rev_1_0.urdf"
"""File name of the 29-DoF G1 (rev 1.0, rubber hands) URDF."""
URDF_RELPATH = Path("cmeel.prefix/share/example-robot-data/robots/g1_description/urdf") / URDF_NAME
"""Where example-robot-data installs the URDF, relative to site-packages."""
DISTRIBUTION = "example-robot-data"
"""The PyPI distribution that ships the URDF."""


def find_urdf(search_roots: Iterable[Path] | None = None) -> Path:
    """Path of the G1 URDF; looks in the installed distribution's file list, then in ``search_roots``.

    With ``search_roots`` given, only those directories (site-packages-like roots) are searched.
    Raises ``FileNotFoundError`` listing every place that was tried.
    """
    tried: list[str] = []
    if search_roots is None:
        try:
            dist = importlib.metadata.distribution(DISTRIBUTION)
        except importlib.metadata.PackageNotFoundError:
            tried.append(f"distribution {DISTRIBUTION!r} (not installed)")
        else:
            for f in dist.files or ():
                if f.as_posix().endswith(URDF_RELPATH.as_posix()):
                    p = Path(str(dist.locate_file(f)))
                    if p.is_file():
                        return p
                    tried.append(str(p))
        roots = [Path(sysconfig.get_paths()["purelib"]), Path(sysconfig.get_paths()["platlib"])]
        roots += [Path(p) for p in sys.path if p.endswith("site-packages")]
    else:
        roots = [Path(r) for r in search_roots]
    for root in dict.fromkeys(roots):
        p = root / URDF_RELPATH
        if p.is_file():
            return p
        tried.append(str(p))
    raise FileNotFoundError(
        f"G1 URDF {URDF_NAME} not found; install {DISTRIBUTION}==6.0.0. Tried: " + "; ".join(tried)
    )


@lru_cache(maxsize=1)
def urdf_path() -> Path:
    """pathlib.Path of g1_29dof_rev_1_0.urdf from the installed example-robot-data."""
    return find_urdf()


def mesh_dir() -> Path:
    """Folder of the STL meshes the URDF references."""
    return urdf_path().parent.parent / "meshes"


@dataclass(frozen=True)
class UrdfJoint:
    """One ``<joint>`` of the URDF."""

    name: str
    """Joint name."""
    type: str
    """URDF joint type: revolute, fixed, ..."""
    parent: str
    """Parent link name."""
    child: str
    """Child link name."""
    xyz: np.ndarray
    """[3] origin translation in the parent link frame."""
    rpy: np.ndarray
    """[3] origin roll-pitch-yaw (fixed axes X, Y, Z)."""
    axis: np.ndarray
    """[3] rotation axis in the child frame."""
    lower: float = 0.0
    """Lower position limit (rad)."""
    upper: float = 0.0
    """Upper position limit (rad)."""
    effort: float = 0.0
    """URDF effort limit (N*m)."""
    velocity: float = 0.0
    """URDF velocity limit (rad/s)."""


@dataclass(frozen=True)
class UrdfSphere:
    """A ``<collision>`` sphere of a link."""

    link: str
    """Link the sphere belongs to."""
    center: np.ndarray
    """[3] centre in the link frame."""
    radius: float
    """Radius (m)."""


@dataclass(frozen=True)
class UrdfRobot:
    """The parts of the URDF the G1 model needs."""

    name: str
    """Robot name."""
    root: str
    """Root link (pelvis)."""
    joints: dict[str, UrdfJoint]
    """All joints by name, in file order."""
    link_mass: dict[str, float]
    """Mass of every link with an ``<inertial>``."""
    spheres: tuple[UrdfSphere, ...] = field(default=())
    """Collision spheres (the G1 feet carry four each)."""

    @property
    def actuated(self) -> tuple[str, ...]:
        """Revolute joint names in file order (= Pinocchio order = Unitree SDK motor order)."""
        return tuple(n for n, j in self.joints.items() if j.type in ("revolute", "continuous"))

    def joint_to_child(self, link: str) -> UrdfJoint:
        """The joint whose child is ``link``."""
        for j in self.joints.values():
            if j.child == link:
                return j
        raise KeyError(f"link {link!r}: no joint has it as child (root is {self.root!r})")

    def chain(self, link: str) -> list[UrdfJoint]:
        """Joints from the root down to ``link``, root first."""
        out: list[UrdfJoint] = []
        while link != self.root:
            j = self.joint_to_child(link)
            out.append(j)
            link = j.parent
        return out[::-1]


def _floats(text: str | None, n: int, where: str) -> np.ndarray:
    vals = np.array([float(v) for v in (text or " ".join(["0"] * n)).split()], dtype=np.float64)
    if vals.shape != (n,):
        raise ValueError(f"{where}: expected {n} numbers, got {text!r}")
    return vals


def parse_urdf(path: str | Path) -> UrdfRobot:
    """Parse joints, link masses and collision spheres; errors name the file and element."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise ValueError(f"{path}: cannot parse URDF ({exc})") from exc
    joints: dict[str, UrdfJoint] = {}
    for el in root.findall("joint"):
        name = el.get("name", "")
        where = f"{path}: joint {name!r}"
        origin = el.find("origin")
        axis = el.find("axis")
        limit = el.find("limit")
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None:
            raise ValueError(f"{where}: missing <parent> or <child>")
        jtype = el.get("type", "")
        if jtype == "revolute" and limit is None:
            raise ValueError(f"{where}: revolute joint without <limit>")
        lim = limit.attrib if limit is not None else {}
        joints[name] = UrdfJoint(
            name=name,
            type=jtype,
            parent=parent.get("link", ""),
            child=child.get("link", ""),
            xyz=_floats(origin.get("xyz") if origin is not None else None, 3, f"{where} origin xyz"),
            rpy=_floats(origin.get("rpy") if origin is not None else None, 3, f"{where} origin rpy"),
            axis=_floats(axis.get("xyz") if axis is not None else "1 0 0", 3, f"{where} axis"),
            lower=float(lim.get("lower", 0.0)),
            upper=float(lim.get("upper", 0.0)),
            effort=float(lim.get("effort", 0.0)),
            velocity=float(lim.get("velocity", 0.0)),
        )
    link_mass: dict[str, float] = {}
    spheres: list[UrdfSphere] = []
    for link in root.findall("link"):
        lname = link.get("name", "")
        mass = link.find("inertial/mass")
        if mass is not None:
            link_mass[lname] = float(mass.get("value", "0"))
        for col in link.findall("collision"):
            sph = col.find("geometry/sphere")
            if sph is None:
                continue
            origin = col.find("origin")
            where = f"{path}: link {lname!r} collision sphere"
            spheres.append(UrdfSphere(lname, _floats(origin.get("xyz") if origin is not None else None, 3, where),
                                      float(sph.get("radius", "0"))))
    children = {j.child for j in joints.values()}
    roots = [link.get("name", "") for link in root.findall("link") if link.get("name") not in children]
    if len(roots) != 1:
        raise ValueError(f"{path}: expected one root link, found {roots}")
    return UrdfRobot(root.get("name", ""), roots[0], joints, link_mass, tuple(spheres))


def rpy_to_matrix(rpy: Sequence[float]) -> np.ndarray:
    """[3, 3] rotation of URDF roll-pitch-yaw: Rz(yaw) @ Ry(pitch) @ Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def axis_angle_to_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """[3, 3] rotation by ``angle`` about the unit ``axis`` (Rodrigues)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def link_pose(robot: UrdfRobot, link: str, joint_pos: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """(R [3, 3], p [3]) of ``link`` in the root frame; joints missing from ``joint_pos`` sit at 0."""
    rot, pos = np.eye(3), np.zeros(3)
    for j in robot.chain(link):
        local = rpy_to_matrix(j.rpy)
        if j.type in ("revolute", "continuous"):
            local = local @ axis_angle_to_matrix(j.axis, joint_pos.get(j.name, 0.0))
        pos = pos + rot @ j.xyz
        rot = rot @ local
    return rot, pos
