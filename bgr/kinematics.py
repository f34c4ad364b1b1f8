"""Batched forward kinematics and geometric Jacobians of a serial chain read from a URDF.

Engine-free (numpy; the URDF read by bgr.robot.urdf): the arm's low-level controller needs the palm
pose and its Jacobian for damped least-squares IK, and it must be the same on every physics backend.
`fk`, `fk_and_jacobian` and `link_frames` take numpy arrays or torch tensors (bgr.arrays.namespace): the
chain's constants are copied once to each device a tensor path asks for.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from bgr.arrays import asarray, namespace
from bgr.errors import BgrError
from bgr.geometry import make_transform, rotvec_exp
from bgr.robot.spec import RobotSpecError
from bgr.robot.urdf import UrdfJoint, UrdfModel, composed_model, read_urdf

_MOVABLE = ("revolute", "continuous", "prismatic")
_SUPPORTED = _MOVABLE + ("fixed",)


class KinematicsError(BgrError, ValueError):
    """A URDF or chain request is malformed; the message names the file, link or joint."""


def _read(urdf_path: str | Path) -> UrdfModel:
    """The URDF's model (bgr.robot.urdf, the one URDF reader), its errors as KinematicsError."""
    try:
        return read_urdf(urdf_path)
    except RobotSpecError as exc:
        raise KinematicsError(str(exc)) from None


def urdf_links(urdf_path: str | Path) -> list[str]:
    """Link names of a URDF in file order."""
    return list(_read(urdf_path).link_names)


def _path_joints(model: UrdfModel, base_link: str, tip_link: str) -> list[UrdfJoint]:
    """Joints from base_link down to tip_link, base first."""
    for name, link in (("base_link", base_link), ("tip_link", tip_link)):
        if link not in model.links:
            raise KinematicsError(f"{model.source}: {name} {link!r} is not a link of the URDF "
                                  f"(links: {sorted(model.links)})")
    chain = model.chain(base_link, tip_link)
    if chain is None:
        raise KinematicsError(f"{model.source}: base_link {base_link!r} is not an ancestor of tip_link {tip_link!r}")
    return chain


def fixed_transform(urdf_path: str | Path, from_link: str, to_link: str) -> np.ndarray:
    """4x4 pose of `to_link` in `from_link` when every joint between them is fixed."""
    model = _read(urdf_path)
    T = np.eye(4)
    for j in _path_joints(model, from_link, to_link):
        if j.type != "fixed":
            raise KinematicsError(f"{model.source}: joint {j.name!r} ({j.type}) between {from_link!r} and "
                                  f"{to_link!r} is not fixed")
        T = T @ j.origin
    return T


def _limits(j: UrdfJoint) -> tuple[float, float, float, float]:
    """lower, upper, velocity, effort of a movable joint; infinite where the URDF gives none."""
    get = lambda v, default: default if v is None else v
    lower, upper = (-np.inf, np.inf) if j.type == "continuous" else (get(j.lower, -np.inf), get(j.upper, np.inf))
    return lower, upper, get(j.velocity, np.inf), get(j.effort, np.inf)


def _joint_transforms(axes: np.ndarray, prismatic: np.ndarray, q: np.ndarray, rev=None) -> np.ndarray:
    """(n, N, 4, 4) motion of every joint about/along its axis by q (N, n), in one vectorised pass.

    Joint-major, so each joint's (N, 4, 4) block is contiguous; the rotations come from one
    rotvec_exp call over all joints (the same elementwise arithmetic as one call per joint).
    axes, prismatic (and rev = ~prismatic) in q's namespace and on its device.
    """
    xp = namespace(q)
    n = axes.shape[0]
    v = xp.permute_dims(q, (1, 0))[:, :, None] * axes[:, None, :]     # (n, N, 3): q_i * axis_i
    M = np.zeros((n, q.shape[0], 4, 4)) if xp is np else xp.zeros((n, q.shape[0], 4, 4), dtype=q.dtype,
                                                                     device=q.device)
    M[..., 3, 3] = 1.0
    rev = ~prismatic if rev is None else rev
    if rev.any():
        M[rev, :, :3, :3] = rotvec_exp(v[rev])
    if prismatic.any():
        M[prismatic, :, :3, :3] = asarray(np.eye(3), xp, like=q)
        M[prismatic, :, :3, 3] = v[prismatic]
    return M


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
        self._on_device: dict = {}   # device -> the constants of _walk as tensors there (see _constants)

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
        return cls.from_model(_read(urdf_path), base_link, tip_link, joint_names, tip_offset_pos, tip_offset_quat,
                              base_pos, base_quat)

    @classmethod
    def from_model(cls, model: UrdfModel, base_link: str, tip_link: str, joint_names: Sequence[str],
                   tip_offset_pos=(0.0, 0.0, 0.0), tip_offset_quat=(1.0, 0.0, 0.0, 0.0),
                   base_pos=(0.0, 0.0, 0.0), base_quat=(1.0, 0.0, 0.0, 0.0)) -> "SerialChain":
        """`from_urdf` on a parsed model (e.g. a robot's composed description)."""
        chain = _path_joints(model, base_link, tip_link)
        for j in chain:
            if j.type not in _SUPPORTED or j.mimic:
                kind = "mimic" if j.mimic else j.type
                raise KinematicsError(f"{model.source}: joint {j.name!r} on the chain {base_link!r} -> {tip_link!r} "
                                      f"is of type {kind!r}; supported: {_SUPPORTED}")
        movable = [j for j in chain if j.type in _MOVABLE]
        found = [j.name for j in movable]
        if tuple(found) != tuple(joint_names):
            raise KinematicsError(f"{model.source}: movable joints from {base_link!r} to {tip_link!r} are {found}, "
                                  f"expected joint_names {list(joint_names)}")
        pre, acc = [], np.eye(4)
        for j in chain:
            acc = acc @ j.origin
            if j.type in _MOVABLE:
                pre.append(acc)
                acc = np.eye(4)
        post = acc @ make_transform(tip_offset_pos, tip_offset_quat)
        n = len(movable)
        axes = [np.asarray(j.axis, dtype=float) / np.linalg.norm(j.axis) for j in movable]
        limits = np.array([_limits(j) for j in movable]).reshape(n, 4)
        return cls(found, np.asarray(pre).reshape(n, 4, 4), np.asarray(axes).reshape(n, 3),
                   [j.type == "prismatic" for j in movable], post, make_transform(base_pos, base_quat),
                   lower=limits[:, 0], upper=limits[:, 1], velocity=limits[:, 2], effort=limits[:, 3])

    def with_tip_offset(self, T_offset: np.ndarray) -> "SerialChain":
        """Same chain whose tip frame is moved by T_offset (4x4, expressed in the current tip frame)."""
        return SerialChain(self.joint_names, self.pre, self.axes, self.prismatic,
                           self.post @ np.asarray(T_offset, dtype=float), self.base,
                           self.lower, self.upper, self.velocity, self.effort)

    def _check_q(self, q) -> np.ndarray:
        q = asarray(q, namespace(q))
        if q.ndim != 2 or q.shape[1] != self.dof:
            raise ValueError(f"SerialChain: q must have shape (N, {self.dof}) for joints "
                             f"{list(self.joint_names)}, got {tuple(q.shape)}")
        return q

    def _constants(self, q) -> dict:
        """base, pre, axes, post, prismatic (and ~prismatic) in q's namespace, on its device (copied once per device)."""
        xp = namespace(q)
        if xp is np:
            return {"base": self.base, "pre": self.pre, "axes": self.axes, "post": self.post,
                    "prismatic": self.prismatic, "rev": ~self.prismatic}
        dev = q.device
        if dev not in self._on_device:
            put = lambda a, dtype=None: asarray(a, xp, like=q, dtype=dtype)  # noqa: E731
            self._on_device[dev] = {"base": put(self.base), "pre": put(self.pre), "axes": put(self.axes),
                                    "post": put(self.post), "prismatic": put(self.prismatic, xp.bool),
                                    "rev": put(~self.prismatic, xp.bool)}
        return self._on_device[dev]

    def _walk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Child frame of every movable joint (N,n,4,4), joint axes and origins in world (N,n,3), and the
        last joint's child frame (N,4,4): one pass along the chain."""
        xp, c = namespace(q), self._constants(q)
        N = q.shape[0]
        T = xp.broadcast_to(c["base"], (N, 4, 4))
        empty = np.empty if xp is np else (lambda shape: xp.empty(shape, dtype=q.dtype, device=q.device))
        frames = empty((N, self.dof, 4, 4))
        axes_w = empty((N, self.dof, 3))
        origins_w = empty((N, self.dof, 3))
        M = _joint_transforms(c["axes"], c["prismatic"], q, c["rev"])
        for i in range(self.dof):
            T = xp.matmul(T, c["pre"][i])
            axes_w[:, i] = xp.matmul(T[:, :3, :3], c["axes"][i])
            origins_w[:, i] = T[:, :3, 3]
            T = xp.matmul(T, M[i])
            frames[:, i] = T
        return frames, axes_w, origins_w, T

    def _forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Tip pose (N,4,4), joint axes in world (N,n,3) and joint origins in world (N,n,3)."""
        _, axes_w, origins_w, T = self._walk(q)
        return namespace(q).matmul(T, self._constants(q)["post"]), axes_w, origins_w

    def fk(self, q) -> np.ndarray:
        """World pose of the tip frame, (N, 4, 4), for joint positions q (N, n)."""
        return self._forward(self._check_q(q))[0]

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian (N, 6, n) at the tip, world frame: rows [linear velocity; angular velocity]."""
        return self.fk_and_jacobian(q)[1]

    def fk_and_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """fk(q) and jacobian(q) from one pass along the chain."""
        q = self._check_q(q)
        xp = namespace(q)
        T, axes_w, origins_w = self._forward(q)
        J = np.zeros((T.shape[0], 6, self.dof)) if xp is np else xp.zeros((T.shape[0], 6, self.dof),
                                                                          dtype=q.dtype, device=q.device)
        a, lever = xp.permute_dims(axes_w, (2, 0, 1)), xp.permute_dims(T[:, None, :3, 3] - origins_w, (2, 0, 1))   # (3, N, n)
        # Revolute: [a x lever; a], written out (np.cross's arithmetic, without its overhead); prismatic: [a; 0].
        J[:, 0] = a[1] * lever[2] - a[2] * lever[1]
        J[:, 1] = a[2] * lever[0] - a[0] * lever[2]
        J[:, 2] = a[0] * lever[1] - a[1] * lever[0]
        J[:, 3:] = xp.permute_dims(axes_w, (0, 2, 1))
        if self.prismatic.any():
            pri = self._constants(q)["prismatic"]
            J[:, :3, pri] = xp.permute_dims(axes_w[:, pri], (0, 2, 1))
            J[:, 3:, pri] = 0.0
        return T, J

    def link_frames(self, q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World pose of the child frame of every movable joint (N, n, 4, 4), with joint axes and origins (N, n, 3).

        Link geometry (collision capsules) rides on these frames; `point_jacobian` differentiates it.
        """
        frames, axes_w, origins_w, _ = self._walk(self._check_q(q))
        return frames, axes_w, origins_w

    def point_jacobian(self, axes_w: np.ndarray, origins_w: np.ndarray, links, points) -> np.ndarray:
        """Linear Jacobians (N, P, 3, n) of world points (N, P, 3), point p fixed to the frame of joint links[p].

        axes_w, origins_w: from `link_frames`; joints after links[p] do not move point p.
        """
        links = np.asarray(links, dtype=int).reshape(-1)
        points = np.asarray(points, dtype=float)
        lever = points[:, :, None, :] - origins_w[:, None]                     # (N, P, n, 3)
        cols = np.where(self.prismatic[None, None, :, None], axes_w[:, None],
                        np.cross(axes_w[:, None], lever))                       # (N, P, n, 3)
        moves = np.arange(self.dof)[None, :] <= links[:, None]                  # (P, n)
        return (cols * moves[None, :, :, None]).transpose(0, 1, 3, 2)


def palm_chain(spec) -> SerialChain:
    """The arm chain of a RobotSpec from its base link to the palm frame, mounted at spec.mount_pos/quat.

    Read from the composed description (every part, drops applied, .xacro compiled; the URDF's own limits):
    every joint between the arm's last joint and the palm must be fixed.
    """
    try:
        model = composed_model(spec.description)
    except RobotSpecError as exc:
        raise KinematicsError(str(exc)) from None
    palm = spec.hand.palm
    if palm.link not in model.links:
        raise KinematicsError(f"palm_chain: palm link {palm.link!r} is in none of the description files "
                              f"{[str(p.file) for p in spec.description]}")
    path = model.chain(spec.flange_link, palm.link)
    for j in path or ():
        if j.type != "fixed":
            raise KinematicsError(f"palm_chain: joint {j.name!r} ({j.type}) between the flange {spec.flange_link!r} "
                                  f"and the palm link {palm.link!r} is not fixed")
    chain = SerialChain.from_model(model, spec.base_link, palm.link, spec.arm.joints,
                                   base_pos=spec.mount_pos, base_quat=spec.mount_quat)
    return chain.with_tip_offset(make_transform(palm.pos, palm.quat))
