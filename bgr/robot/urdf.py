"""URDF reading and composition: one URDF file per robot that MuJoCo, PyBullet and SAPIEN all load.

Read with ElementTree (yourdfpy rejects the <capsule> primitive that all three engines accept).
`composed_urdf(spec)` merges the description parts of a `RobotSpec` (later parts fixed to their
`parent_link`), makes every mesh path absolute, writes the spec's joint limits, effort and passive
damping into the joints, gives frame-only links a tiny inertial (PyBullet gives a link without one
1 kg) and writes the result atomically into a cache folder keyed by its content hash.
"""

from __future__ import annotations

import copy
import hashlib
import math
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np

from bgr.cache import cache_dir
from bgr.geometry import rpy_to_mat
from bgr.robot.spec import DescriptionPart, RobotSpecError

if TYPE_CHECKING:
    from bgr.robot.spec import RobotSpec

MOVING_TYPES = ("revolute", "prismatic")
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
FRAME_MASS = 1e-5          # kg, given to links without <inertial> (not the root)
FRAME_INERTIA = 1e-10      # kg m^2


# ----------------------------------------------------------------------------- rotations


def matrix_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of `bgr.geometry.rpy_to_mat` (pitch in [-pi/2, pi/2]; yaw = 0 at gimbal lock)."""
    pitch = math.asin(max(-1.0, min(1.0, -float(R[2, 0]))))
    if abs(math.cos(pitch)) > 1e-9:
        return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])
    return math.atan2(-R[1, 2], R[1, 1]), pitch, 0.0


def quat_to_matrix(quat: Sequence[float]) -> np.ndarray:
    """Unit quaternion (w, x, y, z) to a rotation matrix."""
    w, x, y, z = (float(v) for v in quat)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(R: np.ndarray) -> tuple[float, float, float, float]:
    """Rotation matrix to a unit quaternion (w, x, y, z) with w >= 0."""
    t = float(np.trace(R))
    if t > 0:
        s = 2.0 * math.sqrt(t + 1.0)
        q = (0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s)
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 0.0))
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = (R[j, i] + R[i, j]) / s
        v[k] = (R[k, i] + R[i, k]) / s
        q = ((R[k, j] - R[j, k]) / s, v[0], v[1], v[2])
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q)
    if q[0] < 0:
        q = -q
    return tuple(float(v) for v in q)


def transform(xyz: Sequence[float], R: np.ndarray) -> np.ndarray:
    """4x4 homogeneous transform from a translation and a rotation matrix."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(xyz, dtype=float)
    return T


# ----------------------------------------------------------------------------- model


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint; `lower`/`upper`/`effort`/`velocity` are None where the URDF gives none."""

    name: str
    type: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float | None
    upper: float | None
    effort: float | None
    velocity: float | None
    damping: float
    friction: float
    mimic: bool = False         # follows another joint (<mimic>): not an independent degree of freedom

    @property
    def origin(self) -> np.ndarray:
        """Child frame in the parent link frame at zero joint position (4x4)."""
        return transform(self.xyz, rpy_to_mat(self.rpy))

    def motion(self, q: float) -> np.ndarray:
        """Transform added by the joint at position q (4x4, in the joint frame)."""
        if self.type in ("revolute", "continuous"):
            a = np.asarray(self.axis, dtype=float)
            a = a / np.linalg.norm(a)
            K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            return transform((0, 0, 0), np.eye(3) + math.sin(q) * K + (1 - math.cos(q)) * K @ K)
        if self.type == "prismatic":
            a = np.asarray(self.axis, dtype=float)
            return transform(q * a / np.linalg.norm(a), np.eye(3))
        return np.eye(4)


@dataclass(frozen=True)
class UrdfLink:
    """One URDF link: mass (None without <inertial>) and whether it has collision geometry."""

    name: str
    mass: float | None
    n_collision: int
    n_visual: int


@dataclass(frozen=True)
class UrdfModel:
    """Links and joints of one URDF, a tree rooted at `root`."""

    name: str
    links: dict[str, UrdfLink]
    joints: dict[str, UrdfJoint]
    root: str
    source: str

    @property
    def link_names(self) -> tuple[str, ...]:
        return tuple(self.links)

    def joint(self, name: str) -> UrdfJoint:
        if name not in self.joints:
            raise KeyError(f"{self.source}: no joint named {name!r}")
        return self.joints[name]

    def parent_joint(self, link: str) -> UrdfJoint | None:
        """The joint whose child is `link` (None for the root)."""
        for j in self.joints.values():
            if j.child == link:
                return j
        return None

    def chain(self, base: str, tip: str) -> list[UrdfJoint] | None:
        """Joints from `base` down to `tip`, root side first; None if `tip` is not below `base`."""
        out: list[UrdfJoint] = []
        link = tip
        while link != base:
            j = self.parent_joint(link)
            if j is None:
                return None
            out.append(j)
            link = j.parent
        return out[::-1]

    def descendants(self, link: str) -> set[str]:
        """Links strictly below `link`."""
        children: dict[str, list[str]] = {}
        for j in self.joints.values():
            children.setdefault(j.parent, []).append(j.child)
        out: set[str] = set()
        stack = list(children.get(link, ()))
        while stack:
            c = stack.pop()
            out.add(c)
            stack.extend(children.get(c, ()))
        return out

    def moving_joints(self) -> tuple[str, ...]:
        return tuple(n for n, j in self.joints.items() if j.type != "fixed")

    def link_pose(self, link: str, q: dict[str, float] | None = None) -> np.ndarray:
        """Pose (4x4) of `link` in the root frame at joint positions `q` (missing joints at 0)."""
        q = q or {}
        T = np.eye(4)
        for j in self.chain(self.root, link) or ():
            T = T @ j.origin @ j.motion(q.get(j.name, 0.0))
        return T


def _floats(text: str | None, n: int, default: tuple[float, ...], where: str) -> tuple[float, ...]:
    if text is None:
        return default
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        raise RobotSpecError(f"{where}: expected {n} numbers, got {text!r}") from None
    if len(values) != n:
        raise RobotSpecError(f"{where}: expected {n} numbers, got {text!r}")
    return values


def _opt_float(el: ET.Element | None, attr: str, where: str) -> float | None:
    if el is None or el.get(attr) is None:
        return None
    try:
        return float(el.get(attr))
    except ValueError:
        raise RobotSpecError(f"{where}: attribute {attr!r} must be a number, got {el.get(attr)!r}") from None


def model_from_element(robot: ET.Element, source: str) -> UrdfModel:
    """Build a `UrdfModel` from a parsed <robot> element, checking that it is a tree."""
    if robot.tag != "robot":
        raise RobotSpecError(f"{source}: root element is <{robot.tag}>, expected <robot>")
    links: dict[str, UrdfLink] = {}
    for el in robot.findall("link"):
        name = el.get("name")
        if not name:
            raise RobotSpecError(f"{source}: a <link> has no name")
        if name in links:
            raise RobotSpecError(f"{source}: link {name!r} is defined twice")
        mass_el = el.find("inertial/mass")
        links[name] = UrdfLink(name, _opt_float(mass_el, "value", f"{source}: link {name!r} <mass>"),
                               len(el.findall("collision")), len(el.findall("visual")))
    joints: dict[str, UrdfJoint] = {}
    for el in robot.findall("joint"):
        name = el.get("name")
        where = f"{source}: joint {name!r}"
        if not name:
            raise RobotSpecError(f"{source}: a <joint> has no name")
        if name in joints:
            raise RobotSpecError(f"{source}: joint {name!r} is defined twice")
        jtype = el.get("type")
        if jtype not in JOINT_TYPES:
            raise RobotSpecError(f"{where}: type {jtype!r}, expected one of {', '.join(JOINT_TYPES)}")
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None or not parent.get("link") or not child.get("link"):
            raise RobotSpecError(f"{where}: needs <parent link=...> and <child link=...>")
        for role, link in (("parent", parent.get("link")), ("child", child.get("link"))):
            if link not in links:
                raise RobotSpecError(f"{where}: {role} link {link!r} is not defined")
        origin, axis, limit, dyn = el.find("origin"), el.find("axis"), el.find("limit"), el.find("dynamics")
        xyz = _floats(origin.get("xyz") if origin is not None else None, 3, (0.0, 0.0, 0.0), f"{where} <origin xyz>")
        rpy = _floats(origin.get("rpy") if origin is not None else None, 3, (0.0, 0.0, 0.0), f"{where} <origin rpy>")
        ax = _floats(axis.get("xyz") if axis is not None else None, 3, (1.0, 0.0, 0.0), f"{where} <axis xyz>")
        if jtype != "fixed" and np.linalg.norm(ax) < 1e-12:
            raise RobotSpecError(f"{where}: <axis xyz> is zero")
        joints[name] = UrdfJoint(
            name, jtype, parent.get("link"), child.get("link"), xyz, rpy, ax,
            _opt_float(limit, "lower", where), _opt_float(limit, "upper", where),
            _opt_float(limit, "effort", where), _opt_float(limit, "velocity", where),
            _opt_float(dyn, "damping", where) or 0.0, _opt_float(dyn, "friction", where) or 0.0,
            mimic=el.find("mimic") is not None,
        )
    children = [j.child for j in joints.values()]
    for c in set(children):
        if children.count(c) > 1:
            raise RobotSpecError(f"{source}: link {c!r} is the child of several joints")
    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise RobotSpecError(f"{source}: expected one root link, found {roots or 'none (a cycle)'}")
    model = UrdfModel(robot.get("name", ""), links, joints, roots[0], source)
    if len(model.descendants(model.root)) != len(links) - 1:
        raise RobotSpecError(f"{source}: the links do not form one tree")
    return model


def parse_urdf(path: str | os.PathLike) -> ET.Element:
    """The <robot> element of a URDF (or .xacro) file; RobotSpecError naming the file if it cannot be read."""
    path = Path(path)
    if not path.is_file():
        raise RobotSpecError(f"{path}: URDF file not found")
    if is_xacro(path):
        return ET.fromstring(compile_xacro(path))
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as e:
        raise RobotSpecError(f"{path}: not valid XML ({e})") from None


def is_xacro(path: str | os.PathLike) -> bool:
    """Whether a description file is xacro (`.xacro`, `.urdf.xacro`): compiled to URDF before reading."""
    return Path(path).name.lower().endswith(".xacro")


def compile_xacro(path: Path) -> str:
    """URDF text of a .xacro file, compiled with the optional `xacrodoc` package (package:// paths kept)."""
    try:
        from xacrodoc import XacroDoc  # optional: pip install 'bgr[xacro]'
    except ImportError:
        raise RobotSpecError(f"{path}: a .xacro description needs the Python package 'xacrodoc', which is not "
                             "installed (pip install 'bgr[xacro]'), or give a compiled .urdf") from None
    try:
        doc = XacroDoc.from_file(str(path), resolve_packages=False)
        return doc.to_urdf_string(pretty=False)
    except Exception as e:     # xacro raises its own XacroException, ValueError, OSError, ...
        raise RobotSpecError(f"{path}: xacro could not compile it ({type(e).__name__}: {e})") from None


# Parsed files by (path as given, mtime, size): the loader's parse of a description file is the one the
# kinematics (bgr.kinematics.palm_chain) and the composition read again.
_ELEMENTS: dict[tuple[str, int, int], ET.Element] = {}
_MODELS: dict[tuple[str, int, int], UrdfModel] = {}


def _file_key(path: str | os.PathLike) -> tuple[str, int, int] | None:
    try:
        stat = Path(path).stat()
    except OSError:
        return None
    return str(path), stat.st_mtime_ns, stat.st_size


def read_element(path: str | os.PathLike) -> ET.Element:
    """A fresh copy of the <robot> element of a description file, parsed once per version of the file."""
    key = _file_key(path)
    if key is None:
        return parse_urdf(path)                                  # names the missing file
    if key not in _ELEMENTS:
        _ELEMENTS[key] = parse_urdf(path)
    return copy.deepcopy(_ELEMENTS[key])


def read_urdf(path: str | os.PathLike) -> UrdfModel:
    """Read one URDF file into a `UrdfModel`, parsed once per version of the file (models are read-only)."""
    key = _file_key(path)
    if key is None:
        return model_from_element(parse_urdf(path), str(path))
    if key not in _MODELS:
        _MODELS[key] = model_from_element(read_element(path), str(path))
    return _MODELS[key]


def drop_subtrees(robot: ET.Element, names: Sequence[str], source: str) -> set[str]:
    """Remove named links (each with everything below it) and named joints (with their child's subtree), in place.

    Returns the removed link names. A name that is neither a link nor a joint, or the root link, is an error.
    """
    model = model_from_element(robot, source)
    doomed: set[str] = set()
    for name in names:
        if name in model.links:
            if name == model.root:
                raise RobotSpecError(f"{source}: drop: {name!r} is the root link; it cannot be dropped")
            top = name
        elif name in model.joints:
            top = model.joints[name].child
        else:
            raise RobotSpecError(f"{source}: drop: {name!r} is neither a link nor a joint of the file "
                                 f"(links: {', '.join(model.links)})")
        doomed |= {top} | model.descendants(top)
    for el in list(robot):
        if el.tag == "link" and el.get("name") in doomed:
            robot.remove(el)
        elif el.tag == "joint" and el.find("child") is not None and el.find("child").get("link") in doomed:
            robot.remove(el)
        elif el.tag in ("transmission", "gazebo") and _mentions(el, doomed, model):
            robot.remove(el)
    return doomed


def _mentions(el: ET.Element, links: set[str], model: UrdfModel) -> bool:
    """Whether a <transmission>/<gazebo> element refers to a removed link or a joint into one."""
    joints = {n for n, j in model.joints.items() if j.child in links}
    refs = {el.get("reference", "")} | {j.get("name", "") for j in el.iter("joint")}
    return bool(refs & (links | joints))


def part_element(part: DescriptionPart) -> ET.Element:
    """The <robot> element of one description part, its `drop` applied."""
    el = read_element(part.file)
    if part.drop:
        drop_subtrees(el, part.drop, str(part.file))
    return el


def part_model(part: DescriptionPart) -> UrdfModel:
    """The `UrdfModel` of one description part, its `drop` applied."""
    if not part.drop:
        return read_urdf(part.file)
    return model_from_element(part_element(part), f"{part.file} (dropped: {', '.join(part.drop)})")


# ----------------------------------------------------------------------------- composition


def _resolve_mesh(filename: str, urdf: Path, where: str) -> Path:
    """Absolute path of a mesh named in `urdf`: relative, absolute, file:// or package://NAME/rest."""
    if filename.startswith("file://"):
        p = Path(filename[len("file://"):])
        p = p if p.is_absolute() else urdf.parent / p
    elif filename.startswith("package://"):
        package, _, rest = filename[len("package://"):].partition("/")
        p = None
        for folder in (urdf.parent, *urdf.parent.parents):
            if folder.name == package and (folder / rest).exists():
                p = folder / rest
                break
            if (folder / package / rest).exists():
                p = folder / package / rest
                break
        if p is None:
            raise RobotSpecError(f"{where}: mesh {filename!r}: package {package!r} not found in any folder "
                                 f"above {urdf.parent}; use a path relative to the URDF")
    else:
        p = Path(filename)
        p = p if p.is_absolute() else urdf.parent / p
    p = p.resolve()
    if not p.is_file():
        raise RobotSpecError(f"{where}: mesh {filename!r} not found (looked for {p})")
    return p


def compose_element(parts: Sequence[DescriptionPart], name: str = "robot") -> ET.Element:
    """One <robot> element from the parts: meshes absolute, parts after the first fixed to parent_link.

    Written in one canonical order whatever the parts' own: every material, then every link (part by
    part), then every joint (part by part, each part's attachment joint before its own joints), then
    anything else. One URDF cut into parts therefore composes to the same file as before the cut.
    """
    robot = ET.Element("robot", {"name": name})
    link_names: set[str] = set()
    joint_names: set[str] = set()
    materials: dict[str, bytes] = {}
    buckets: dict[str, list[ET.Element]] = {"material": [], "link": [], "joint": [], "other": []}
    for k, part in enumerate(parts):
        path = Path(part.file)
        el = part_element(part)
        model = model_from_element(el, str(path))      # validates the part on its own
        clash = link_names & set(model.links)
        if clash:
            raise RobotSpecError(f"{path}: link names {sorted(clash)} already used by an earlier part")
        clash = joint_names & set(model.joints)
        if clash:
            raise RobotSpecError(f"{path}: joint names {sorted(clash)} already used by an earlier part")
        for mesh in el.iter("mesh"):
            fn = mesh.get("filename")
            if not fn:
                raise RobotSpecError(f"{path}: a <mesh> has no filename")
            mesh.set("filename", str(_resolve_mesh(fn, path, str(path))))
        if k > 0:
            if part.parent_link is None:
                raise RobotSpecError(f"{path}: description part {k} needs a parent_link")
            if part.parent_link not in link_names:
                raise RobotSpecError(f"{path}: parent_link {part.parent_link!r} is not a link of an earlier part")
            jname = f"{part.parent_link}_to_{model.root}"
            if jname in joint_names or jname in model.joints:
                raise RobotSpecError(f"{path}: attachment joint name {jname!r} is already used")
            joint = ET.Element("joint", {"name": jname, "type": "fixed"})
            ET.SubElement(joint, "parent", {"link": part.parent_link})
            ET.SubElement(joint, "child", {"link": model.root})
            rpy = matrix_to_rpy(quat_to_matrix(part.quat))
            ET.SubElement(joint, "origin", {"xyz": _fmt(part.pos), "rpy": _fmt(rpy)})
            buckets["joint"].append(joint)
            joint_names.add(jname)
        for child in el:
            if child.tag == "material":
                key = child.get("name", "")
                body = ET.tostring(child)
                if key in materials:
                    if materials[key] != body:
                        raise RobotSpecError(f"{path}: material {key!r} differs from an earlier part's")
                    continue
                materials[key] = body
            buckets[child.tag if child.tag in buckets else "other"].append(child)
        link_names |= set(model.links)
        joint_names |= set(model.joints)
    for tag in ("material", "link", "joint", "other"):
        robot.extend(buckets[tag])
    return robot


def _fmt(values: Iterable[float]) -> str:
    return " ".join(repr(float(v) + 0.0) for v in values)


def _apply_spec(robot: ET.Element, spec: "RobotSpec") -> None:
    """Write the spec's limits, effort and passive damping into the actuated joints (in place)."""
    params = {}
    for group in (spec.arm, spec.hand.group):
        for i, name in enumerate(group.joints):
            params[name] = (group.lower[i], group.upper[i], group.effort[i], group.damping[i])
    for joint in robot.findall("joint"):
        name = joint.get("name")
        if name not in params:
            continue
        lower, upper, effort, damping = params[name]
        if joint.get("type") == "continuous":      # bounded to the spec's limits, as every engine then loads it
            joint.set("type", "revolute")
        limit = joint.find("limit")
        if limit is None:
            limit = ET.SubElement(joint, "limit")
        limit.set("lower", repr(float(lower)))
        limit.set("upper", repr(float(upper)))
        limit.set("effort", repr(float(effort)))
        dyn = joint.find("dynamics")
        if dyn is None:
            dyn = ET.SubElement(joint, "dynamics")
        dyn.set("damping", repr(float(damping)))


def _fill_frame_inertials(robot: ET.Element, root: str) -> None:
    """Give non-root links without <inertial> a tiny one (PyBullet would give them 1 kg)."""
    for link in robot.findall("link"):
        if link.get("name") == root or link.find("inertial") is not None:
            continue
        inertial = ET.Element("inertial")
        ET.SubElement(inertial, "origin", {"xyz": "0 0 0", "rpy": "0 0 0"})
        ET.SubElement(inertial, "mass", {"value": repr(FRAME_MASS)})
        i = repr(FRAME_INERTIA)
        ET.SubElement(inertial, "inertia", {"ixx": i, "ixy": "0", "ixz": "0", "iyy": i, "iyz": "0", "izz": i})
        link.insert(0, inertial)


def _engine_elements_only(robot: ET.Element) -> None:
    """Remove what no engine here reads and some cannot parse (<transmission>, <gazebo>: SAPIEN reads
    `<mechanicalReduction>reduction</...>` of the xArm6 URDF as a number and fails); in place."""
    for child in list(robot):
        if child.tag not in ("material", "link", "joint"):
            robot.remove(child)


def _balance_inertias(robot: ET.Element) -> None:
    """Principal moments a <= b <= c with a + b < c (physically impossible; MuJoCo refuses the model,
    e.g. the xArm6 URDF's link2) get c = a + b (less 1 ppm), same principal axes; valid inertias are left as written."""
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    for inertia in robot.iter("inertia"):
        try:
            xx, xy, xz, yy, yz, zz = (float(inertia.get(k, "0")) for k in keys)
        except ValueError:
            continue                      # the URDF reader reports malformed numbers
        w, R = np.linalg.eigh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
        if w[0] + w[1] >= w[2] * (1.0 - 1e-9):
            continue
        w[2] = (w[0] + w[1]) * (1.0 - 1e-6)     # strictly inside: MuJoCo rounds the boundary case
        I = R @ np.diag(w) @ R.T
        for k, v in zip(keys, (I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2])):
            inertia.set(k, repr(float(v)))


def composed_model(parts: Sequence[DescriptionPart]) -> UrdfModel:
    """The `UrdfModel` of the composed parts (what `composed_urdf` writes, before spec values)."""
    return model_from_element(compose_element(parts), " + ".join(str(p.file) for p in parts))


def robot_model(spec: "RobotSpec") -> UrdfModel:
    """The composed `UrdfModel` of a spec, with the spec's joint limits, effort and damping."""
    el = compose_element(spec.description, spec.name)
    _apply_spec(el, spec)
    return model_from_element(el, str(spec.source))


def composed_urdf_text(spec: "RobotSpec", visuals: bool = True) -> str:
    """Text of the composed URDF of `spec` (see `composed_urdf`)."""
    el = compose_element(spec.description, spec.name)
    _apply_spec(el, spec)
    _fill_frame_inertials(el, model_from_element(el, str(spec.source)).root)
    _engine_elements_only(el)
    _balance_inertias(el)
    if not visuals:
        for link in el.findall("link"):
            for v in link.findall("visual"):
                link.remove(v)
    ET.indent(el, space="  ")
    header = f"<!-- Composed by bgr from {spec.source}; do not edit (regenerated on demand). -->\n"
    return '<?xml version="1.0"?>\n' + header + ET.tostring(el, encoding="unicode") + "\n"


def composed_urdf(spec: "RobotSpec", visuals: bool = True, directory: str | os.PathLike | None = None) -> Path:
    """Path of ONE URDF file for the whole robot, written atomically into the cache (content-hashed).

    `visuals=False` strips every <visual> (SAPIEN builds render materials for visuals and fails on
    machines without a GPU). Mesh paths are absolute; joints carry the spec's limits, effort and
    passive damping. Every engine loads this file.
    """
    text = composed_urdf_text(spec, visuals)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", spec.name) or "robot"
    folder = Path(directory) if directory is not None else cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{stem}-{digest}{'' if visuals else '-novisual'}.urdf"
    if path.is_file() and path.read_text() == text:
        return path
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{stem}-", suffix=".urdf.tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


# ----------------------------------------------------------------------------- helpers


def joint_limits(model: UrdfModel, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) arrays of the named joints' URDF limits (nan where the URDF has none)."""
    lo = [model.joint(n).lower for n in names]
    hi = [model.joint(n).upper for n in names]
    return (np.array([np.nan if v is None else v for v in lo], dtype=float),
            np.array([np.nan if v is None else v for v in hi], dtype=float))


def joint_axes(model: UrdfModel, names: Sequence[str]) -> np.ndarray:
    """(n, 3) unit axes of the named joints, in each joint's own frame."""
    axes = np.array([model.joint(n).axis for n in names], dtype=float).reshape(-1, 3)
    return axes / np.linalg.norm(axes, axis=1, keepdims=True)


def joint_types(model: UrdfModel, names: Sequence[str]) -> tuple[str, ...]:
    return tuple(model.joint(n).type for n in names)


def total_mass(model: UrdfModel) -> float:
    """Sum of the links' <inertial> masses (kg); links without one count 0."""
    return float(sum(link.mass or 0.0 for link in model.links.values()))


def link_names(model: UrdfModel) -> tuple[str, ...]:
    return model.link_names
