"""Joint-space mass matrix of a robot from its URDF inertials, and the damping ratios of its PD gains.

Engine-free (numpy): M(q) = sum over links of m J_v^T J_v + J_w^T I J_w at each link's centre of mass,
with J the link's geometric Jacobian over the actuated joints. A joint servo kp, kd on a joint of
effective inertia M_ii + armature has damping ratio kd / (2 sqrt(kp (M_ii + armature))); critical (1)
at kd = 2 sqrt(kp (M_ii + armature)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bgr.geometry import rpy_to_mat
from bgr.robot.spec import RobotSpec
from bgr.robot.urdf import compose_element, model_from_element


@dataclass(frozen=True)
class Inertial:
    """A link's mass (kg), centre of mass (m) and inertia about it (3x3, kg m^2), in the link frame."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray


def link_inertials(spec: RobotSpec) -> dict[str, Inertial]:
    """The <inertial> of every link of the composed description that has one."""
    out = {}
    for link in compose_element(spec.description, spec.name).findall("link"):
        el = link.find("inertial")
        if el is None or el.find("mass") is None:
            continue
        origin = el.find("origin")
        xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
        rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
        i = el.find("inertia")
        g = (lambda k: float(i.get(k, "0"))) if i is not None else (lambda k: 0.0)
        tensor = np.array([[g("ixx"), g("ixy"), g("ixz")], [g("ixy"), g("iyy"), g("iyz")], [g("ixz"), g("iyz"), g("izz")]])
        R = rpy_to_mat(rpy)
        out[link.get("name")] = Inertial(float(el.find("mass").get("value")), np.array(xyz), R @ tensor @ R.T)
    return out


def mass_matrix(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    """(nq, nq) joint-space mass matrix at q (spec.joint_names order), without armature."""
    model = model_from_element(compose_element(spec.description, spec.name), str(spec.source))
    inertials = link_inertials(spec)
    index = {j: k for k, j in enumerate(spec.joint_names)}
    qmap = dict(zip(spec.joint_names, np.asarray(q, dtype=float)))
    M = np.zeros((spec.nq, spec.nq))
    for link, inertial in inertials.items():
        chain = model.chain(model.root, link) or []
        T = np.eye(4)
        cols = []                                    # (joint index, prismatic?, axis world, origin world)
        for j in chain:
            F = T @ j.origin
            if j.name in index:
                a = F[:3, :3] @ (np.asarray(j.axis, dtype=float) / np.linalg.norm(j.axis))
                cols.append((index[j.name], j.type == "prismatic", a, F[:3, 3]))
            T = F @ j.motion(qmap.get(j.name, 0.0))
        if not cols:
            continue
        c = T[:3, :3] @ inertial.com + T[:3, 3]
        I = T[:3, :3] @ inertial.inertia @ T[:3, :3].T
        Jv, Jw = np.zeros((3, spec.nq)), np.zeros((3, spec.nq))
        for k, prismatic, a, o in cols:
            if prismatic:
                Jv[:, k] = a
            else:
                Jv[:, k] = np.cross(a, c - o)
                Jw[:, k] = a
        M += inertial.mass * Jv.T @ Jv + Jw.T @ I @ Jw
    return M


def damping_ratios(kp: np.ndarray, kd: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """kd / (2 sqrt(kp inertia)) per joint (nan where kp = 0); inertia = M_ii + armature."""
    kp, kd, inertia = (np.asarray(x, dtype=float) for x in (kp, kd, inertia))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(kp > 0, kd / (2.0 * np.sqrt(kp * inertia)), np.nan)


def critical_kd(kp: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """The kd of damping ratio 1 for each joint: 2 sqrt(kp inertia)."""
    return 2.0 * np.sqrt(np.asarray(kp, dtype=float) * np.asarray(inertia, dtype=float))
