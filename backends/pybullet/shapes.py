"""ObjectSpec and TableSpec as Bullet collision shapes, poses and mass properties (pure geometry + shape ids).

Bullet's GEOM_CYLINDER and GEOM_CAPSULE have their axis along local z, as bgr's canonical shapes;
`height` is the full length of the cylinder (part), twice bgr's half length. Ellipsoids and meshes
collide as convex hulls; their collision margin is set to zero so the hull is not inflated.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from bgr.objects.mesh import convex_hull, object_inertia
from bgr.objects.spec import ObjectSpec
from bgr.scene import TableSpec


def wxyz_to_xyzw(q) -> list[float]:
    return [float(q[1]), float(q[2]), float(q[3]), float(q[0])]


def xyzw_to_wxyz(q) -> np.ndarray:
    return np.array([q[3], q[0], q[1], q[2]], dtype=float)


def ellipsoid_vertices(semi_axes, rings: int = 12, sectors: int = 24) -> np.ndarray:
    """Points on an ellipsoid whose convex hull approximates it (poles and the +-x, +-y extremes included).

    Bullet has no ellipsoid primitive. With 12 rings and 24 sectors the hull has 266 vertices, its
    extents along x, y, z are exact and no surface point lies more than 0.9 % of a semi-axis inside.
    """
    if sectors % 4:
        raise ValueError(f"ellipsoid_vertices: sectors must be a multiple of 4, got {sectors}")
    lat = np.pi * np.arange(1, rings) / rings
    lon = 2.0 * np.pi * np.arange(sectors) / sectors
    st, ct = np.sin(lat)[:, None], np.cos(lat)[:, None]
    ring = np.stack([st * np.cos(lon), st * np.sin(lon), np.broadcast_to(ct, (rings - 1, sectors))], axis=-1)
    unit = np.vstack([[[0.0, 0.0, 1.0]], ring.reshape(-1, 3), [[0.0, 0.0, -1.0]]])
    return unit * np.asarray(semi_axes, dtype=float)


def hull_vertices(spec: ObjectSpec) -> np.ndarray | None:
    """Convex-hull vertices (object frame, scaled) of an ellipsoid or mesh object; None for Bullet primitives."""
    if spec.shape == "mesh":
        v, _ = convex_hull(spec.mesh_file, spec.size[0])
        return v
    if spec.shape == "ellipsoid":
        return ellipsoid_vertices(spec.size)
    return None


def create_object_shape(spec: ObjectSpec, client: int) -> int:
    """A Bullet collision shape of `spec` in its canonical frame; raises naming the object on failure."""
    s = spec.size
    if spec.shape == "box":
        sid = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(s), physicsClientId=client)
    elif spec.shape == "sphere":
        sid = p.createCollisionShape(p.GEOM_SPHERE, radius=float(s[0]), physicsClientId=client)
    elif spec.shape == "cylinder":
        sid = p.createCollisionShape(p.GEOM_CYLINDER, radius=float(s[0]), height=2.0 * float(s[1]),
                                     physicsClientId=client)
    elif spec.shape == "capsule":
        sid = p.createCollisionShape(p.GEOM_CAPSULE, radius=float(s[0]), height=2.0 * float(s[1]),
                                     physicsClientId=client)
    else:
        sid = p.createCollisionShape(p.GEOM_MESH, vertices=hull_vertices(spec).tolist(), physicsClientId=client)
    if sid < 0:
        raise RuntimeError(f"object {spec.name!r}: PyBullet could not create a {spec.shape} collision shape")
    return sid


def is_hull(spec: ObjectSpec) -> bool:
    """True where the object collides as a convex hull (its margin must be zeroed)."""
    return spec.shape in ("ellipsoid", "mesh")


def inertial_frame(spec: ObjectSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Principal moments (3,), centre of mass (3,) and principal-axes quaternion (wxyz) in the object frame.

    Bullet estimates capsule and hull inertia from bounding boxes; the solid-body values of
    `bgr.objects.mesh.object_inertia` (the ones MuJoCo computes) are set instead.
    """
    inertia = object_inertia(spec)
    return np.asarray(inertia.moments, float), np.asarray(inertia.com, float), np.asarray(inertia.quat, float)


def table_pose(table: TableSpec) -> tuple[np.ndarray, np.ndarray]:
    """Centre (3,) and wxyz orientation of the table box: its top face passes through top_center."""
    pitch = float(table.pitch)
    quat = np.array([np.cos(pitch / 2.0), 0.0, np.sin(pitch / 2.0), 0.0])
    normal = np.array([np.sin(pitch), 0.0, np.cos(pitch)])   # R_y(pitch) @ z
    center = np.asarray(table.top_center, dtype=float) - float(table.half_extents[2]) * normal
    return center, quat


def table_rest_pose(table: TableSpec, height: float) -> np.ndarray:
    """A pose (7,) whose origin lies `height` above the table's top centre along its normal, aligned with it."""
    center, quat = table_pose(table)
    pitch = float(table.pitch)
    normal = np.array([np.sin(pitch), 0.0, np.cos(pitch)])
    top = center + float(table.half_extents[2]) * normal
    return np.concatenate([top + height * normal, quat])
