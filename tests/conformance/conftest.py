"""Fixtures of the cross-engine conformance suite: one parameter per installed backend, scenes, a URDF reference.

Every case builds its scenes through the public contract only (SceneSpec, TableSpec, PhysicsSpec,
`make_backend`) and compares against an expectation computed here, independently of every engine:
a small URDF reader with forward kinematics and rigid-body inertia (numpy + xml.etree; yourdfpy
does not read the <capsule> elements of the default robot), closed forms, or physical laws.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from bgr.backends import available_backends, make_backend

# Engines whose joints have a reflected rotor inertia (armature). Bullet has none, but the PyBullet
# backend's servo emulates it (its joints follow MuJoCo's armature-loaded implicit step; docs/engines.md).
HAS_ARMATURE = {"mujoco": True, "sapien": True, "pybullet": True, "mujoco_warp": True}
# Engines whose cases are in the slow tier: MuJoCo Warp compiles its CPU kernels on first use (minutes from a
# clean cache; docs/engines.md) and launches ~200 kernels per step.
SLOW_ENGINES = {"mujoco_warp"}


@pytest.fixture(params=[pytest.param(b, marks=pytest.mark.slow) if b in SLOW_ENGINES else b
                        for b in available_backends()])
def backend_name(request) -> str:
    """Name of one installed backend; every conformance case runs once per engine."""
    return request.param


@pytest.fixture
def has_armature(backend_name) -> bool:
    """Whether this engine models joint armature (reflected rotor inertia); see docs/engines.md."""
    if backend_name not in HAS_ARMATURE:
        raise KeyError(f"backend {backend_name!r}: add whether it models joint armature to HAS_ARMATURE "
                       f"in tests/conformance/conftest.py")
    return HAS_ARMATURE[backend_name]


@pytest.fixture
def make():
    """A factory `make(name, scene, num_envs, **kw)` (one thread unless told) whose backends close after the test.

    The engines' build-time fidelity warnings (documented in docs/engines.md) are silenced here.
    """
    made = []

    def _make(name, scene, num_envs, **kwargs):
        kwargs.setdefault("num_threads", 1)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            b = make_backend(name, scene, num_envs, **kwargs)
        made.append(b)
        return b

    yield _make
    for b in made:
        b.close()


_MEASURED: dict[tuple[str, str], str] = {}


@pytest.fixture
def measure(backend_name):
    """`measure(case, text)`: note a measured value of this engine; the run ends with a case x engine table."""

    def _note(case: str, text: str) -> None:
        _MEASURED[(case, backend_name)] = text

    return _note


def pytest_terminal_summary(terminalreporter):
    """Print every measured value as one case x engine table (the numbers behind docs/engines.md)."""
    if not _MEASURED:
        return
    engines = sorted({e for _, e in _MEASURED})
    cases = sorted({c for c, _ in _MEASURED})
    terminalreporter.section("conformance: measured values")
    terminalreporter.write_line("| case | " + " | ".join(engines) + " |")
    terminalreporter.write_line("|---" * (len(engines) + 1) + "|")
    for c in cases:
        terminalreporter.write_line(f"| {c} | " + " | ".join(_MEASURED.get((c, e), "-") for e in engines) + " |")


@pytest.fixture(scope="session")
def robot():
    """The default robot spec (arm + 20-DoF hand)."""
    from bgr.robot.loader import load_robot

    return load_robot("default")


@pytest.fixture(scope="session")
def urdf(robot) -> "UrdfModel":
    """The robot's composed URDF (the file every backend loads), parsed independently of the engines."""
    from bgr.robot.urdf import composed_urdf

    out = composed_urdf(robot)
    text = str(out)
    if text.lstrip().startswith("<"):
        return UrdfModel.from_string(text)
    return UrdfModel.from_string(Path(text).read_text())


# ----------------------------------------------------------------------------- rotations


def rpy_matrix(rpy) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def axis_angle(axis, angle: float) -> np.ndarray:
    """Rotation matrix about a unit axis (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


# ----------------------------------------------------------------------------- URDF reference


@dataclass(frozen=True)
class Inertial:
    mass: float
    com: np.ndarray          # (3,) in the link frame
    inertia: np.ndarray      # (3, 3) about the com, in the link frame (rotated by the inertial origin)


@dataclass(frozen=True)
class Collision:
    kind: str                # box, capsule, sphere, cylinder
    pos: np.ndarray          # (3,) in the link frame
    rot: np.ndarray          # (3, 3) in the link frame
    size: tuple              # box: half extents; capsule/cylinder: (radius, half length); sphere: (radius,)


@dataclass(frozen=True)
class Joint:
    name: str
    type: str
    parent: str
    child: str
    pos: np.ndarray
    rot: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float


def _vec(el, attr: str, default: str) -> np.ndarray:
    text = default if el is None else el.get(attr, default)
    return np.array([float(t) for t in text.split()], dtype=float)


class UrdfModel:
    """Links, inertials, primitive collisions and joints of a URDF; forward kinematics from the root."""

    def __init__(self, root: ET.Element):
        self.inertials: dict[str, Inertial] = {}
        self.collisions: dict[str, list[Collision]] = {}
        self.joints: dict[str, Joint] = {}
        for link in root.findall("link"):
            name = link.get("name")
            self.collisions[name] = []
            ine = link.find("inertial")
            if ine is not None:
                org = ine.find("origin")
                rot = rpy_matrix(_vec(org, "rpy", "0 0 0"))
                i = ine.find("inertia")
                v = {k: float(i.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
                tensor = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                                   [v["ixz"], v["iyz"], v["izz"]]])
                self.inertials[name] = Inertial(float(ine.find("mass").get("value")), _vec(org, "xyz", "0 0 0"),
                                                rot @ tensor @ rot.T)
            for col in link.findall("collision"):
                org = col.find("origin")
                geom = col.find("geometry")[0]
                if geom.tag == "box":
                    size = tuple(_vec(geom, "size", "0 0 0") / 2)
                elif geom.tag in ("capsule", "cylinder"):
                    size = (float(geom.get("radius")), float(geom.get("length")) / 2)
                elif geom.tag == "sphere":
                    size = (float(geom.get("radius")),)
                else:
                    raise ValueError(f"collision geometry <{geom.tag}> of link {name!r}: not a primitive")
                self.collisions[name].append(Collision(geom.tag, _vec(org, "xyz", "0 0 0"),
                                                       rpy_matrix(_vec(org, "rpy", "0 0 0")), size))
        for j in root.findall("joint"):
            org, lim = j.find("origin"), j.find("limit")
            self.joints[j.get("name")] = Joint(
                j.get("name"), j.get("type"), j.find("parent").get("link"), j.find("child").get("link"),
                _vec(org, "xyz", "0 0 0"), rpy_matrix(_vec(org, "rpy", "0 0 0")), _vec(j.find("axis"), "xyz", "1 0 0"),
                float(lim.get("lower", "0")) if lim is not None else 0.0,
                float(lim.get("upper", "0")) if lim is not None else 0.0,
            )
        children = {j.child for j in self.joints.values()}
        roots = [n for n in self.collisions if n not in children]
        if len(roots) != 1:
            raise ValueError(f"URDF: expected one root link, got {roots}")
        self.root = roots[0]
        self.child_joints: dict[str, list[Joint]] = {}
        for j in self.joints.values():
            self.child_joints.setdefault(j.parent, []).append(j)

    @classmethod
    def from_string(cls, text: str) -> "UrdfModel":
        return cls(ET.fromstring(text))

    def fk(self, q: dict[str, float], base: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """(4, 4) world transform of every link for joint positions `q` by name (missing: 0)."""
        out = {self.root: np.eye(4) if base is None else base}
        stack = [self.root]
        while stack:
            parent = stack.pop()
            for j in self.child_joints.get(parent, []):
                t = np.eye(4)
                t[:3, :3], t[:3, 3] = j.rot, j.pos
                if j.type in ("revolute", "continuous"):
                    m = np.eye(4)
                    m[:3, :3] = axis_angle(j.axis, q.get(j.name, 0.0))
                    t = t @ m
                elif j.type == "prismatic":
                    m = np.eye(4)
                    m[:3, 3] = j.axis / np.linalg.norm(j.axis) * q.get(j.name, 0.0)
                    t = t @ m
                out[j.child] = out[parent] @ t
                stack.append(j.child)
        return out

    def subtree(self, link: str) -> list[str]:
        """`link` and every link below it."""
        out, stack = [], [link]
        while stack:
            n = stack.pop()
            out.append(n)
            stack += [j.child for j in self.child_joints.get(n, [])]
        return out

    def axis_inertia(self, joint: str, q: dict[str, float]) -> float:
        """Inertia (kg m^2) of the rigid subtree beyond `joint` about the joint axis, other joints locked at q."""
        j = self.joints[joint]
        poses = self.fk(q)
        tj = poses[j.parent] @ np.block([[j.rot, j.pos[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]])
        a = tj[:3, :3] @ (j.axis / np.linalg.norm(j.axis))
        p = tj[:3, 3]
        total = 0.0
        for link in self.subtree(j.child):
            ine = self.inertials.get(link)
            if ine is None:
                continue
            t = poses[link]
            c = t[:3, :3] @ ine.com + t[:3, 3]
            rot_i = t[:3, :3] @ ine.inertia @ t[:3, :3].T
            r = np.cross(c - p, a)
            total += float(a @ rot_i @ a + ine.mass * r @ r)
        return total
