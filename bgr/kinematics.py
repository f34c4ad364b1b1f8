"""Batched forward kinematics and geometric Jacobians of a serial chain read from a URDF.

Engine-free (numpy + xml.etree): the arm's low-level controller needs the palm pose and its
Jacobian for damped least-squares IK, and it must be the same on every physics backend.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from bgr.geometry import make_transform, rpy_to_mat, rotvec_exp

_MOVABLE = ("revolute", "continuous", "prismatic")
_SUPPORTED = _MOVABLE + ("fixed",)


class KinematicsError(ValueError):
    """A URDF or chain request is malformed; the message names the file, link or joint."""


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint: its parent->child origin transform, axis (joint frame) and limits."""

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray          # (4, 4) child joint frame in the parent link frame at q = 0
    axis: np.ndarray            # (3,) unit axis in the joint frame
    lower: float
    upper: float
    velocity: float
    effort: float


def _floats(text: str | None, default: Sequence[float], what: str) -> np.ndarray:
    if text is None:
        return np.asarray(default, dtype=float)
    try:
        vals = np.asarray([float(t) for t in text.split()], dtype=float)
    except ValueError as exc:
        raise KinematicsError(f"{what}: expected numbers, got {text!r}") from exc
    if vals.shape != (len(default),):
        raise KinematicsError(f"{what}: expected {len(default)} numbers, got {text!r}")
    return vals


def parse_urdf_joints(urdf_path: str | Path) -> dict[str, UrdfJoint]:
    """All joints of a URDF keyed by child link (a URDF tree has one parent joint per link)."""
    path = Path(urdf_path)
    if not path.is_file():
        raise KinematicsError(f"URDF not found: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise KinematicsError(f"{path}: not valid XML ({exc})") from exc
    if root.tag != "robot":
        raise KinematicsError(f"{path}: root element is <{root.tag}>, expected <robot>")
    by_child: dict[str, UrdfJoint] = {}
    for el in root.findall("joint"):
        name = el.get("name")
        jtype = el.get("type")
        where = f"{path}: joint {name!r}"
        parent, child = el.find("parent"), el.find("child")
        if name is None or jtype is None or parent is None or child is None:
            raise KinematicsError(f"{where}: needs name, type, <parent link> and <child link>")
        origin_el = el.find("origin")
        xyz = _floats(origin_el.get("xyz") if origin_el is not None else None, (0, 0, 0), f"{where} origin xyz")
        rpy = _floats(origin_el.get("rpy") if origin_el is not None else None, (0, 0, 0), f"{where} origin rpy")
        origin = np.eye(4)
        origin[:3, :3] = rpy_to_mat(rpy)
        origin[:3, 3] = xyz
        axis_el = el.find("axis")
        axis = _floats(axis_el.get("xyz") if axis_el is not None else None, (1, 0, 0), f"{where} axis")
        if jtype in _MOVABLE:
            norm = np.linalg.norm(axis)
            if norm < 1e-12:
                raise KinematicsError(f"{where}: zero axis")
            axis = axis / norm
        lim = el.find("limit")
        get = (lambda k, d: float(lim.get(k, d))) if lim is not None else (lambda k, d: float(d))
        lower, upper = (get("lower", -np.inf), get("upper", np.inf)) if jtype != "continuous" else (-np.inf, np.inf)
        joint = UrdfJoint(name, jtype, parent.get("link"), child.get("link"), origin, axis,
                          lower, upper, get("velocity", np.inf), get("effort", np.inf))
        if el.find("mimic") is not None:
            joint = _mark_mimic(joint)
        if joint.child in by_child:
            raise KinematicsError(f"{where}: link {joint.child!r} has two parent joints")
        by_child[joint.child] = joint
    return by_child


def _mark_mimic(joint: UrdfJoint) -> UrdfJoint:
    """Mimic joints are typed 'mimic' so that a chain through one fails with a clear error."""
    return UrdfJoint(joint.name, "mimic", joint.parent, joint.child, joint.origin, joint.axis,
                     joint.lower, joint.upper, joint.velocity, joint.effort)


def urdf_links(urdf_path: str | Path) -> list[str]:
    """Link names of a URDF in file order."""
    path = Path(urdf_path)
    if not path.is_file():
        raise KinematicsError(f"URDF not found: {path}")
    return [el.get("name") for el in ET.parse(path).getroot().findall("link")]


def _path_joints(by_child: dict[str, UrdfJoint], base_link: str, tip_link: str, where: str) -> list[UrdfJoint]:
    """Joints from base_link down to tip_link, base first."""
    links = {j.child for j in by_child.values()} | {j.parent for j in by_child.values()}
    for name, link in (("base_link", base_link), ("tip_link", tip_link)):
        if link not in links:
            raise KinematicsError(f"{where}: {name} {link!r} is not a link of the URDF "
                                  f"(links: {sorted(links)})")
    chain: list[UrdfJoint] = []
    link = tip_link
    while link != base_link:
        if link not in by_child:
            raise KinematicsError(f"{where}: base_link {base_link!r} is not an ancestor of tip_link {tip_link!r}")
        joint = by_child[link]
        chain.append(joint)
        link = joint.parent
    return chain[::-1]


def fixed_transform(urdf_path: str | Path, from_link: str, to_link: str) -> np.ndarray:
    """4x4 pose of `to_link` in `from_link` when every joint between them is fixed."""
    where = f"{urdf_path}"
    chain = _path_joints(parse_urdf_joints(urdf_path), from_link, to_link, where)
    T = np.eye(4)
    for j in chain:
        if j.type != "fixed":
            raise KinematicsError(f"{where}: joint {j.name!r} ({j.type}) between {from_link!r} and "
                                  f"{to_link!r} is not fixed")
        T = T @ j.origin
    return T


def urdf_root_link(urdf_path: str | Path) -> str:
    """The one link of a URDF that is no joint's child."""
    by_child = parse_urdf_joints(urdf_path)
    roots = [l for l in urdf_links(urdf_path) if l not in by_child]
    if len(roots) != 1:
        raise KinematicsError(f"{urdf_path}: expected one root link, found {roots}")
    return roots[0]


def _axis_transforms(axis: np.ndarray, q: np.ndarray, prismatic: bool) -> np.ndarray:
    """(N, 4, 4) motion of one joint about/along its axis by q (N,)."""
    T = np.zeros(q.shape + (4, 4))
    T[:, 3, 3] = 1.0
    if prismatic:
        T[:, :3, :3] = np.eye(3)
        T[:, :3, 3] = q[:, None] * axis
    else:
        T[:, :3, :3] = rotvec_exp(q[:, None] * axis)
    return T


class SerialChain:
    """An unbranched chain of movable joints with fixed transforms between them, batched over worlds.

    tip pose = base @ pre[0] @ M0(q0) @ pre[1] @ M1(q1) ... @ M_{n-1}(q_{n-1}) @ post
    where pre[i] fuses the fixed joints and the origin of movable joint i, and `post` the fixed
    joints after the last movable one and the tip offset.
    """

    def __init__(self, joint_names: Sequence[str], pre: np.ndarray, axes: np.ndarray, prismatic: np.ndarray,
                 post: np.ndarray, base: np.ndarray | None = None, lower=None, upper=None,
                 velocity=None, effort=None):
        self.joint_names = tuple(joint_names)
        n = len(self.joint_names)
        self.pre = np.asarray(pre, dtype=float).reshape(n, 4, 4)
        self.axes = np.asarray(axes, dtype=float).reshape(n, 3)
        self.prismatic = np.asarray(prismatic, dtype=bool).reshape(n)
        self.post = np.asarray(post, dtype=float).reshape(4, 4)
        self.base = np.eye(4) if base is None else np.asarray(base, dtype=float).reshape(4, 4)
        fill = lambda v, d: np.full(n, d) if v is None else np.asarray(v, dtype=float).reshape(n)
        self.lower, self.upper = fill(lower, -np.inf), fill(upper, np.inf)
        self.velocity, self.effort = fill(velocity, np.inf), fill(effort, np.inf)

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    @classmethod
    def from_urdf(cls, urdf_path: str | Path, base_link: str, tip_link: str, joint_names: Sequence[str],
                  tip_offset_pos=(0.0, 0.0, 0.0), tip_offset_quat=(1.0, 0.0, 0.0, 0.0),
                  base_pos=(0.0, 0.0, 0.0), base_quat=(1.0, 0.0, 0.0, 0.0)) -> "SerialChain":
        """Chain from base_link to tip_link; its movable joints must be exactly `joint_names`, in order.

        base_pos/quat: world pose of base_link. tip_offset_pos/quat: the tip frame in tip_link.
        """
        where = f"{urdf_path}"
        chain = _path_joints(parse_urdf_joints(urdf_path), base_link, tip_link, where)
        for j in chain:
            if j.type not in _SUPPORTED:
                raise KinematicsError(f"{where}: joint {j.name!r} on the chain {base_link!r} -> {tip_link!r} "
                                      f"has type {j.type!r}; supported: {_SUPPORTED}")
        movable = [j for j in chain if j.type in _MOVABLE]
        found = [j.name for j in movable]
        if tuple(found) != tuple(joint_names):
            raise KinematicsError(f"{where}: movable joints from {base_link!r} to {tip_link!r} are {found}, "
                                  f"expected joint_names {list(joint_names)}")
        pre, acc = [], np.eye(4)
        for j in chain:
            acc = acc @ j.origin
            if j.type in _MOVABLE:
                pre.append(acc)
                acc = np.eye(4)
        post = acc @ make_transform(tip_offset_pos, tip_offset_quat)
        n = len(movable)
        return cls(found, np.asarray(pre).reshape(n, 4, 4), np.asarray([j.axis for j in movable]).reshape(n, 3),
                   [j.type == "prismatic" for j in movable], post, make_transform(base_pos, base_quat),
                   lower=[j.lower for j in movable], upper=[j.upper for j in movable],
                   velocity=[j.velocity for j in movable], effort=[j.effort for j in movable])

    def with_tip_offset(self, T_offset: np.ndarray) -> "SerialChain":
        """Same chain whose tip frame is moved by T_offset (4x4, expressed in the current tip frame)."""
        return SerialChain(self.joint_names, self.pre, self.axes, self.prismatic,
                           self.post @ np.asarray(T_offset, dtype=float), self.base,
                           self.lower, self.upper, self.velocity, self.effort)

    def _check_q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.dof:
            raise ValueError(f"SerialChain: q must have shape (N, {self.dof}) for joints "
                             f"{list(self.joint_names)}, got {q.shape}")
        return q

    def _forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Tip pose (N,4,4), joint axes in world (N,n,3) and joint origins in world (N,n,3)."""
        N = q.shape[0]
        T = np.broadcast_to(self.base, (N, 4, 4))
        axes_w = np.empty((N, self.dof, 3))
        origins_w = np.empty((N, self.dof, 3))
        for i in range(self.dof):
            T = T @ self.pre[i]
            axes_w[:, i] = T[:, :3, :3] @ self.axes[i]
            origins_w[:, i] = T[:, :3, 3]
            T = T @ _axis_transforms(self.axes[i], q[:, i], bool(self.prismatic[i]))
        return T @ self.post, axes_w, origins_w

    def fk(self, q) -> np.ndarray:
        """World pose of the tip frame, (N, 4, 4), for joint positions q (N, n)."""
        return self._forward(self._check_q(q))[0]

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian (N, 6, n) at the tip, world frame: rows [linear velocity; angular velocity]."""
        return self.fk_and_jacobian(q)[1]

    def fk_and_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """fk(q) and jacobian(q) from one pass along the chain."""
        T, axes_w, origins_w = self._forward(self._check_q(q))
        J = np.zeros((T.shape[0], 6, self.dof))
        rev = ~self.prismatic
        lever = T[:, None, :3, 3] - origins_w
        J[:, :3, rev] = np.cross(axes_w[:, rev], lever[:, rev]).transpose(0, 2, 1)
        J[:, 3:, rev] = axes_w[:, rev].transpose(0, 2, 1)
        J[:, :3, ~rev] = axes_w[:, ~rev].transpose(0, 2, 1)
        return T, J


def palm_chain(spec) -> SerialChain:
    """The arm chain of a RobotSpec from its base link to the palm frame, mounted at spec.mount_pos/quat.

    The palm link may be in the arm's URDF (description[0]) or in a later description part fixed
    to a link of it; every joint between the arm's last joint and the palm must be fixed.
    """
    parts = spec.description
    for p in parts:
        if Path(p.file).suffix.lower() != ".urdf":
            raise KinematicsError(f"palm_chain: description part {p.file} is not a URDF; "
                                  "the engine-free kinematics reads URDF only")
    arm_urdf = parts[0].file
    palm = spec.hand.palm
    palm_T = make_transform(palm.pos, palm.quat)
    mount = dict(base_pos=spec.mount_pos, base_quat=spec.mount_quat)
    if palm.link in urdf_links(arm_urdf):
        chain = SerialChain.from_urdf(arm_urdf, spec.base_link, palm.link, spec.arm.joints, **mount)
        return chain.with_tip_offset(palm_T)
    for p in parts[1:]:
        if palm.link in urdf_links(p.file):
            if p.parent_link is None:
                raise KinematicsError(f"palm_chain: description part {p.file} has no parent_link")
            chain = SerialChain.from_urdf(arm_urdf, spec.base_link, p.parent_link, spec.arm.joints, **mount)
            offset = (make_transform(p.pos, p.quat)
                      @ fixed_transform(p.file, urdf_root_link(p.file), palm.link) @ palm_T)
            return chain.with_tip_offset(offset)
    raise KinematicsError(f"palm_chain: palm link {palm.link!r} is in none of the description files "
                          f"{[str(p.file) for p in parts]}")
