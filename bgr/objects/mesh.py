"""Geometry of objects: convex hulls of mesh files, solid inertia of every shape, rest height.

These are the engine-independent facts every backend and every test checks against: a mesh
object collides as the convex hull of its file (scaled), and all objects are solid with uniform
density, so their inertia follows from shape, size and mass alone.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import NamedTuple

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

from bgr.objects.spec import ObjectSpec


class Inertia(NamedTuple):
    """Mass properties of a solid object in its own (canonical) frame."""

    moments: np.ndarray   # (3,) principal moments of inertia about the centre of mass, kg m^2
    com: np.ndarray       # (3,) centre of mass in the object frame, m
    quat: np.ndarray      # (4,) wxyz rotation from the object frame to the principal axes


@lru_cache(maxsize=256)
def _hull_unit(path: str, mtime_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """Convex hull of a mesh file at scale 1, cached by path and modification time."""
    try:
        loaded = trimesh.load(path, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many exception types for unreadable files
        raise ValueError(f"mesh file {path}: trimesh could not read it ({exc})") from exc
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.vertices) < 4:
        raise ValueError(f"mesh file {path}: expected a triangle mesh with at least 4 vertices")
    hull = loaded.convex_hull
    if hull.volume <= 0:
        raise ValueError(f"mesh file {path}: its convex hull has no volume (flat or degenerate mesh)")
    v = np.array(hull.vertices, dtype=np.float64)
    f = np.array(hull.faces, dtype=np.int32)
    v.setflags(write=False)
    f.setflags(write=False)
    return v, f


def convex_hull(path: str | Path, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Convex hull of the triangle mesh in `path`, vertices scaled by `scale`: (V, 3) float, (F, 3) int.

    Faces are wound counter-clockwise seen from outside (outward normals), as every engine expects.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"mesh file {p}: not found")
    if not scale > 0:
        raise ValueError(f"convex_hull: scale must be > 0, got {scale}")
    v, f = _hull_unit(str(p.resolve()), p.stat().st_mtime_ns)
    return v * float(scale), f.copy()


def hull_mesh(spec: ObjectSpec) -> trimesh.Trimesh:
    """The collision hull of a mesh object as a trimesh (scaled by the spec's size)."""
    if spec.shape != "mesh":
        raise ValueError(f"object {spec.name!r}: hull_mesh needs shape 'mesh', got {spec.shape!r}")
    v, f = convex_hull(spec.mesh_file, spec.size[0])
    return trimesh.Trimesh(vertices=v, faces=f, process=False)


def object_volume(spec: ObjectSpec) -> float:
    """Volume of the solid, m^3."""
    s = spec.size
    if spec.shape == "box":
        return 8.0 * s[0] * s[1] * s[2]
    if spec.shape == "sphere":
        return 4.0 / 3.0 * np.pi * s[0] ** 3
    if spec.shape == "cylinder":
        return np.pi * s[0] ** 2 * 2.0 * s[1]
    if spec.shape == "capsule":
        return np.pi * s[0] ** 2 * 2.0 * s[1] + 4.0 / 3.0 * np.pi * s[0] ** 3
    if spec.shape == "ellipsoid":
        return 4.0 / 3.0 * np.pi * s[0] * s[1] * s[2]
    return float(hull_mesh(spec).volume)


def _capsule_moments(m: float, r: float, h: float) -> np.ndarray:
    """Solid capsule (cylinder radius r, half length h, plus two hemispheres), axis z."""
    v_cyl = np.pi * r**2 * 2 * h
    v_sph = 4.0 / 3.0 * np.pi * r**3
    rho = m / (v_cyl + v_sph)
    mc, ms = rho * v_cyl, rho * v_sph          # cylinder mass, mass of both hemispheres
    izz = mc * r**2 / 2 + ms * 2 * r**2 / 5
    # Cylinder about a transverse axis, plus each hemisphere: own moment about its centroid
    # (83/320 m r^2 for a hemisphere of mass m/2... written for both together) shifted to the centre.
    ixx_cyl = mc * (3 * r**2 + (2 * h) ** 2) / 12
    # Two hemispheres: about their flat face's diameter each has 2/5 (m/2) r^2; the centroid sits at
    # 3r/8 from the face, so shifting face -> centroid -> capsule centre (distance h + 3r/8) gives:
    ixx_hemi = ms * (2 * r**2 / 5 - (3 * r / 8) ** 2 + (h + 3 * r / 8) ** 2)
    return np.array([ixx_cyl + ixx_hemi, ixx_cyl + ixx_hemi, izz])


def object_inertia(spec: ObjectSpec) -> Inertia:
    """Principal moments, centre of mass and principal-axes frame of the solid, uniform-density object.

    Closed forms for the primitives (frame = object frame, com at the origin); the convex hull
    (what collides) for meshes, computed by trimesh.
    """
    m, s = spec.mass, spec.size
    ident = np.array([1.0, 0.0, 0.0, 0.0])
    zero = np.zeros(3)
    if spec.shape == "box":
        a, b, c = (2 * x for x in s)
        mom = m / 12 * np.array([b**2 + c**2, a**2 + c**2, a**2 + b**2])
    elif spec.shape == "sphere":
        mom = np.full(3, 2.0 / 5.0 * m * s[0] ** 2)
    elif spec.shape == "cylinder":
        r, h = s
        t = m * (3 * r**2 + (2 * h) ** 2) / 12
        mom = np.array([t, t, m * r**2 / 2])
    elif spec.shape == "capsule":
        mom = _capsule_moments(m, *s)
    elif spec.shape == "ellipsoid":
        a, b, c = s
        mom = m / 5 * np.array([b**2 + c**2, a**2 + c**2, a**2 + b**2])
    else:
        hull = hull_mesh(spec)
        hull.density = m / hull.volume
        moments, vecs = np.linalg.eigh(hull.moment_inertia)   # about the centre of mass
        if np.linalg.det(vecs) < 0:
            vecs[:, 2] *= -1.0
        return Inertia(moments=moments, com=np.array(hull.center_mass, dtype=float), quat=_mat_to_quat(vecs))
    return Inertia(moments=mom, com=zero, quat=ident)


def rest_height(spec: ObjectSpec) -> float:
    """Height of the object's origin above a flat table when it rests upright in its canonical pose."""
    s = spec.size
    if spec.shape in ("box", "ellipsoid"):
        return float(s[2])
    if spec.shape == "sphere":
        return float(s[0])
    if spec.shape == "cylinder":
        return float(s[1])
    if spec.shape == "capsule":
        return float(s[1] + s[0])
    v, _ = convex_hull(spec.mesh_file, s[0])
    return float(-v[:, 2].min())


def stable_rest_pose(spec: ObjectSpec) -> tuple[float, np.ndarray]:
    """A stable resting pose on a flat table: (height of the object origin, wxyz orientation).

    The canonical pose (`rest_height`) is an unstable balance for a capsule on its end or an
    ellipsoid on a long axis; this lays such objects down: the capsule on its side, the ellipsoid
    on its shortest axis, a mesh that does not stand on its lowest face on the hull face nearest its
    centre of mass (the lowest-energy rest). Boxes, cylinders and spheres rest stably in the
    canonical pose.
    """
    ident = np.array([1.0, 0.0, 0.0, 0.0])
    about_x = np.array([np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0])     # z -> -y
    about_y = np.array([np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0])     # x -> -z
    s = spec.size
    if spec.shape == "capsule":
        return float(s[0]), about_x
    if spec.shape == "ellipsoid":
        k = int(np.argmin(s))
        if s[k] >= s[2]:
            return float(s[2]), ident
        return float(s[k]), (about_y if k == 0 else about_x)
    if spec.shape == "mesh":
        hull = hull_mesh(spec)
        if _rests_on_base(hull):
            return rest_height(spec), ident
        dist = np.einsum("ij,ij->i", hull.triangles_center - hull.center_mass, hull.face_normals)
        f = int(np.argmin(dist))
        rot = trimesh.geometry.align_vectors(hull.face_normals[f], np.array([0.0, 0.0, -1.0]))[:3, :3]
        q = _mat_to_quat(rot)
        z = -(hull.vertices @ rot.T)[:, 2].min()
        return float(z), q
    return rest_height(spec), ident


def _rests_on_base(hull: trimesh.Trimesh, tol: float = 1e-6) -> bool:
    """Whether the hull, z up, stands stably on its lowest face: the centre of mass projects inside it."""
    v = hull.vertices
    base = v[v[:, 2] < v[:, 2].min() + tol][:, :2]
    if len(base) < 3:
        return False
    try:
        eq = ConvexHull(base).equations
    except QhullError:      # collinear base points: an edge, not a face
        return False
    return bool(np.all(eq[:, :2] @ hull.center_mass[:2] + eq[:, 2] < -tol))


def object_extent(spec: ObjectSpec) -> np.ndarray:
    """Axis-aligned bounding box size (3,) of the object in its canonical frame, m."""
    s = spec.size
    if spec.shape in ("box", "ellipsoid"):
        return 2.0 * np.array(s, dtype=float)
    if spec.shape == "sphere":
        return np.full(3, 2.0 * s[0])
    if spec.shape == "cylinder":
        return 2.0 * np.array([s[0], s[0], s[1]])
    if spec.shape == "capsule":
        return 2.0 * np.array([s[0], s[0], s[1] + s[0]])
    v, _ = convex_hull(spec.mesh_file, s[0])
    return v.max(axis=0) - v.min(axis=0)


def _mat_to_quat(r: np.ndarray) -> np.ndarray:
    """wxyz quaternion of a proper rotation matrix (Shepperd's method)."""
    t = np.trace(r)
    if t > 0:
        w = np.sqrt(1.0 + t) / 2
        q = np.array([w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w)])
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        x = np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k]) / 2
        q = np.empty(4)
        q[0] = (r[k, j] - r[j, k]) / (4 * x)
        q[1 + i] = x
        q[1 + j] = (r[j, i] + r[i, j]) / (4 * x)
        q[1 + k] = (r[k, i] + r[i, k]) / (4 * x)
    return q / np.linalg.norm(q)


def top_height(spec: ObjectSpec, quat) -> float:
    """Height of the object's highest point above its origin when rotated by `quat` (wxyz).

    The support function of the shape along world +z: what a top-down detector sees as the
    object's top, relative to the object position.
    """
    w, x, y, z = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    # Third row of the rotation matrix: world z expressed in the object frame.
    u = np.array([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])
    s = np.asarray(spec.size, dtype=float)
    if spec.shape == "box":
        return float(np.abs(u) @ s)
    if spec.shape == "sphere":
        return float(s[0])
    if spec.shape == "ellipsoid":
        return float(np.linalg.norm(u * s))
    if spec.shape == "cylinder":
        return float(s[0] * np.sqrt(max(0.0, 1.0 - u[2] ** 2)) + s[1] * abs(u[2]))
    if spec.shape == "capsule":
        return float(s[0] + s[1] * abs(u[2]))
    v, _ = convex_hull(spec.mesh_file, s[0])
    return float((v @ u).max())
