"""How far each arm link reaches below the palm face at home, against how far the hand itself reaches.

Depth of a link = the largest distance, along the palm normal, of its collision geometry beyond the palm
face plane (> 0: below the face when the palm faces down). The hand in its pre-grasp posture reaches
`hand_reach` below it; an arm link that moves with the palm (follow >= FOLLOW: it descends at least that
fraction of the palm's descent along the normal) and reaches deeper than the hand meets the table or
the object before the fingers do. Engine-free: URDF primitives and mesh vertices (trimesh).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import trimesh

from bgr.geometry import make_transform, rpy_to_mat
from bgr.kinematics import palm_chain
from bgr.robot.spec import RobotSpec, RobotSpecError
from bgr.robot.urdf import UrdfModel, compose_element, model_from_element, transform

FOLLOW = 0.5           # a link descending at least half as fast as the palm moves with it
STEP = 1e-4            # m of palm motion for the follow ratio (finite difference)


@dataclass(frozen=True)
class LinkClearance:
    """One link: depth below the palm face at home (m, > 0 below), the point reaching it, and follow ratio."""

    link: str
    depth: float
    follow: float
    warn: bool


@lru_cache(maxsize=64)
def _mesh_vertices(path: str, scale: tuple[float, float, float]) -> np.ndarray:
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as e:       # trimesh raises many kinds for unreadable files
        raise RobotSpecError(f"{path}: cannot read the mesh ({type(e).__name__}: {e})") from None
    return np.asarray(mesh.vertices, dtype=float) * np.asarray(scale)


def _shape_points(geometry: ET.Element) -> tuple[np.ndarray, float]:
    """Points (k, 3) in the shape frame and a radius to add along any direction (spheres, capsules)."""
    g = geometry[0]
    num = lambda k: float(g.get(k))
    if g.tag == "box":
        h = np.array([float(v) for v in g.get("size").split()]) / 2
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h, 0.0
    if g.tag == "sphere":
        return np.zeros((1, 3)), num("radius")
    if g.tag == "capsule":
        return np.array([[0, 0, -num("length") / 2], [0, 0, num("length") / 2]]), num("radius")
    if g.tag == "cylinder":
        r, h = num("radius"), num("length") / 2
        t = np.linspace(0, 2 * np.pi, 73)[:-1]
        ring = np.stack([r * np.cos(t), r * np.sin(t), np.zeros_like(t)], 1)
        return np.concatenate([ring + [0, 0, -h], ring + [0, 0, h]]), 0.0
    if g.tag == "mesh":
        scale = tuple(float(v) for v in (g.get("scale") or "1 1 1").split())
        return _mesh_vertices(g.get("filename"), scale), 0.0
    return np.zeros((0, 3)), 0.0


def link_geometry(element: ET.Element) -> dict[str, list[tuple[np.ndarray, np.ndarray, float]]]:
    """Collision shapes of every link: (shape pose in the link frame 4x4, points, radius)."""
    out: dict[str, list] = {}
    for link in element.findall("link"):
        shapes = []
        for col in link.findall("collision"):
            o = col.find("origin")
            xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
            rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
            pts, radius = _shape_points(col.find("geometry"))
            if len(pts):
                shapes.append((transform(xyz, rpy_to_mat(rpy)), pts, radius))
        out[link.get("name")] = shapes
    return out


def _lowest(shapes, T_link: np.ndarray, face: np.ndarray, n: np.ndarray) -> tuple[float, np.ndarray] | None:
    """(depth beyond the face along n, that point in the link frame) of a link's geometry, None without any."""
    best = None
    for S, pts, radius in shapes:
        local = pts @ S[:3, :3].T + S[:3, 3]
        world = local @ T_link[:3, :3].T + T_link[:3, 3]
        d = (world - face) @ n + radius
        k = int(np.argmax(d))
        if best is None or d[k] > best[0]:
            n_local = T_link[:3, :3].T @ n
            best = (float(d[k]), local[k] + radius * n_local)
    return best


def _world(model: UrdfModel, spec: RobotSpec, q: dict[str, float], link: str) -> np.ndarray:
    return make_transform(spec.mount_pos, spec.mount_quat) @ model.link_pose(link, q)


def clearances(spec: RobotSpec, q_arm: np.ndarray | None = None) -> tuple[float, list[LinkClearance]]:
    """(hand reach below the palm face at pre-grasp, every arm link's clearance) at arm joints q_arm (default: home)."""
    element = compose_element(spec.description, spec.name)
    model = model_from_element(element, str(spec.source))
    geometry = link_geometry(element)
    chain = palm_chain(spec)
    q_arm = spec.arm_home if q_arm is None else np.asarray(q_arm, dtype=float)
    q = dict(zip(spec.joint_names, np.concatenate([q_arm, spec.hand.pregrasp])))
    T_palm, J = chain.fk_and_jacobian(q_arm[None])
    face, n = T_palm[0, :3, 3], T_palm[0, :3, 2]
    hand_links = model.descendants(spec.flange_link) | {spec.flange_link}
    moved_by_hand = {l for l in hand_links
                     if any(j.name in spec.hand.group.joints for j in model.chain(spec.flange_link, l) or ())}
    reach = max((_lowest(geometry[l], _world(model, spec, q, l), face, n) or (-np.inf,))[0] for l in moved_by_hand)
    # Arm motion that moves the palm STEP along its normal, orientation held (least squares).
    dq = np.linalg.pinv(J[0]) @ np.concatenate([STEP * n, np.zeros(3)])
    q2 = dict(q)
    for k, name in enumerate(spec.arm.joints):
        q2[name] += dq[k]
    out = []
    for link in model.links:
        if link in moved_by_hand or link == spec.hand.palm.link:
            continue
        low = _lowest(geometry[link], _world(model, spec, q, link), face, n)
        if low is None:
            continue
        depth, point = low
        p0 = _world(model, spec, q, link) @ np.append(point, 1.0)
        p1 = _world(model, spec, q2, link) @ np.append(point, 1.0)
        follow = float((p1 - p0)[:3] @ n / STEP)
        out.append(LinkClearance(link, depth, follow, bool(follow >= FOLLOW and depth > reach)))
    return float(reach), out
