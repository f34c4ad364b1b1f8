"""Geometry of objects: convex hulls of mesh files, solid inertia of every shape, rest height.

These are the engine-independent facts every backend and every test checks against: a mesh
object collides as the convex hull of its file (scaled), and all objects are solid with uniform
density, so their inertia follows from shape, size and mass alone.

A compound object (shape "compound") is the union of its convex parts at one density. Its
volume and mass properties are sums over the parts (parallel-axis theorem), which assumes the
parts do not overlap (overlapping volume would be counted twice). Its highest and lowest points
and extents are exact (the support function of a union is the largest of its parts'); its rest
pose is chosen on the convex hull of points sampled on every part's surface (`compound_hull`).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import NamedTuple

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

from bgr.objects.spec import ObjectPart, ObjectSpec


class Inertia(NamedTuple):
    """Mass properties of a solid object in its own (canonical) frame."""

    moments: np.ndarray   # (3,) principal moments of inertia about the centre of mass, kg m^2
    com: np.ndarray       # (3,) centre of mass in the object frame, m
    quat: np.ndarray      # (4,) wxyz rotation from the object frame to the principal axes


@lru_cache(maxsize=4096)   # a 200-object scene of compounds with mesh parts stays cached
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


def part_spec(part: ObjectPart, mass: float = 1.0) -> ObjectSpec:
    """A part of a compound as a stand-alone object in its own frame (for its volume, inertia, support)."""
    return ObjectSpec(f"part_{part.shape}", part.shape, tuple(part.size), mass=mass, mesh_file=part.mesh_file)


def part_rotation(part: ObjectPart) -> np.ndarray:
    """Rotation matrix (3, 3) of a part's frame in the object frame (its quaternion normalised)."""
    q = np.asarray(part.quat, dtype=float)
    n = np.linalg.norm(q)
    if not (np.all(np.isfinite(q)) and n > 1e-9):
        raise ValueError(f"object part {part.shape!r}: quat {part.quat} must be finite and nonzero")
    return _quat_to_mat(q)


def object_volume(spec: ObjectSpec) -> float:
    """Volume of the solid, m^3 (a compound: the sum of its parts', which must not overlap)."""
    s = spec.size
    if spec.shape == "compound":
        return float(sum(object_volume(part_spec(p)) for p in spec.world_parts()))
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
    (what collides) for meshes, computed by trimesh; for a compound, the parts' masses (one density),
    centres of mass and inertia tensors summed with the parallel-axis theorem (parts must not overlap).
    """
    if spec.shape == "compound":
        return _compound_inertia(spec)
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


def inertia_tensor(spec: ObjectSpec) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre of mass (3,) and inertia tensor (3, 3) about the centre of mass, in the object frame."""
    inertia = object_inertia(spec)
    r = _quat_to_mat(inertia.quat)
    return float(spec.mass), np.asarray(inertia.com, float), r @ np.diag(inertia.moments) @ r.T


def _compound_inertia(spec: ObjectSpec) -> Inertia:
    """Mass properties of a compound: parts at one density, tensors shifted to the common com (parallel axes)."""
    parts = spec.world_parts()
    volumes = np.array([object_volume(part_spec(p)) for p in parts])
    rho = spec.mass / volumes.sum()
    masses, coms, tensors = [], [], []
    for p, vol in zip(parts, volumes):
        m_i, c_i, t_i = inertia_tensor(part_spec(p, rho * vol))
        r = part_rotation(p)
        masses.append(m_i)
        coms.append(np.asarray(p.pos, float) + r @ c_i)
        tensors.append(r @ t_i @ r.T)
    masses, coms = np.array(masses), np.array(coms)
    com = masses @ coms / masses.sum()
    total = np.zeros((3, 3))
    for m_i, c_i, t_i in zip(masses, coms, tensors):
        d = c_i - com
        total += t_i + m_i * (float(d @ d) * np.eye(3) - np.outer(d, d))
    moments, vecs = np.linalg.eigh(0.5 * (total + total.T))
    if np.linalg.det(vecs) < 0:
        vecs[:, 2] *= -1.0
    return Inertia(moments=moments, com=com, quat=_mat_to_quat(vecs))


def support(spec: ObjectSpec, u) -> float:
    """max over the solid of x . u (object frame): how far the object reaches along direction `u` (unit).

    Exact for every shape: primitives in closed form, meshes over their hull vertices, a compound
    as the largest of its parts' support values (the support function of a union).
    """
    u = np.asarray(u, dtype=float)
    s = np.asarray(spec.size, dtype=float)
    if spec.shape == "box":
        return float(np.abs(u) @ s)
    if spec.shape == "sphere":
        return float(s[0] * np.linalg.norm(u))
    if spec.shape == "ellipsoid":
        return float(np.linalg.norm(u * s))
    if spec.shape == "cylinder":
        return float(s[0] * np.hypot(u[0], u[1]) + s[1] * abs(u[2]))
    if spec.shape == "capsule":
        return float(s[0] * np.linalg.norm(u) + s[1] * abs(u[2]))
    if spec.shape == "compound":
        return max(float(np.dot(p.pos, u)) + support(part_spec(p), part_rotation(p).T @ u)
                   for p in spec.world_parts())
    v, _ = convex_hull(spec.mesh_file, s[0])
    return float((v @ u).max())


# A primitive part turned so its axis (z) lies along the object's x axis (90 deg about y), wxyz.
PART_ALONG_X = (float(np.sqrt(0.5)), 0.0, float(np.sqrt(0.5)), 0.0)


def part_half_extents(p: ObjectPart) -> np.ndarray:
    """Axis-aligned half extents of a box, sphere or cylinder part, upright or turned by PART_ALONG_X."""
    s = p.size
    if p.shape == "box":
        h = np.array(s, dtype=float)
    elif p.shape == "sphere":
        h = np.full(3, s[0])
    else:                                   # cylinder: (radius, half length)
        h = np.array([s[0], s[0], s[1]])
    return h[[2, 1, 0]] if p.quat == PART_ALONG_X else h


def rest_height(spec: ObjectSpec) -> float:
    """Height of the object's origin above a flat table when it rests upright in its canonical pose."""
    return support(spec, np.array([0.0, 0.0, -1.0]))


def ellipsoid_points(semi_axes, rings: int = 12, sectors: int = 24) -> np.ndarray:
    """Points on an ellipsoid (poles and the +-x, +-y extremes included) whose hull approximates it.

    2 + (rings - 1) sectors points; `sectors` must be a multiple of 4 so the +-x, +-y extremes are
    points and the hull's extents are exact.
    """
    if sectors % 4:
        raise ValueError(f"ellipsoid_points: sectors must be a multiple of 4, got {sectors}")
    lat = np.pi * np.arange(1, rings) / rings
    lon = 2.0 * np.pi * np.arange(sectors) / sectors
    st, ct = np.sin(lat)[:, None], np.cos(lat)[:, None]
    ring = np.stack([st * np.cos(lon), st * np.sin(lon), np.broadcast_to(ct, (rings - 1, sectors))], axis=-1)
    unit = np.vstack([[[0.0, 0.0, 1.0]], ring.reshape(-1, 3), [[0.0, 0.0, -1.0]]])
    return unit * np.asarray(semi_axes, dtype=float)


def surface_points(spec: ObjectSpec, sectors: int = 48) -> np.ndarray:
    """Points (P, 3) on the surface of a convex solid, object frame, whose convex hull approximates it.

    Box corners and mesh hull vertices are exact; curved surfaces are sampled (`sectors` points
    around a circle), so their hull lies inside the solid by at most 1 - cos(pi / sectors) of a radius.
    """
    s = np.asarray(spec.size, dtype=float)
    if spec.shape == "box":
        return np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float) * s
    if spec.shape in ("sphere", "ellipsoid"):
        return ellipsoid_points(np.broadcast_to(s, 3) if spec.shape == "sphere" else s, sectors // 4, sectors)
    if spec.shape == "cylinder":
        a = 2.0 * np.pi * np.arange(sectors) / sectors
        rim = np.column_stack([s[0] * np.cos(a), s[0] * np.sin(a)])
        return np.vstack([np.column_stack([rim, np.full(sectors, z)]) for z in (-s[1], s[1])])
    if spec.shape == "capsule":
        ball = ellipsoid_points(np.full(3, s[0]), sectors // 4, sectors)
        up, down = ball[:, 2] >= -1e-12, ball[:, 2] <= 1e-12      # the equator ring goes to both ends
        return np.vstack([ball[up] + [0.0, 0.0, s[1]], ball[down] - [0.0, 0.0, s[1]]])
    if spec.shape == "compound":
        return np.vstack([np.asarray(p.pos, float) + surface_points(part_spec(p), sectors) @ part_rotation(p).T
                          for p in spec.world_parts()])
    v, _ = convex_hull(spec.mesh_file, s[0])
    return v


def compound_hull(spec: ObjectSpec) -> trimesh.Trimesh:
    """Convex hull of a compound: of points on every part's surface (`surface_points`), object frame."""
    if spec.shape != "compound":
        raise ValueError(f"object {spec.name!r}: compound_hull needs shape 'compound', got {spec.shape!r}")
    hull = trimesh.convex.convex_hull(surface_points(spec))
    if hull.volume <= 0:
        raise ValueError(f"object {spec.name!r}: the convex hull of its parts has no volume")
    return hull


def stable_rest_pose(spec: ObjectSpec) -> tuple[float, np.ndarray]:
    """A stable resting pose on a flat table: (height of the object origin, wxyz orientation).

    The canonical pose (`rest_height`) is an unstable balance for a capsule on its end or an
    ellipsoid on a long axis; this lays such objects down: the capsule on its side, the ellipsoid
    on its shortest axis, a mesh that does not stand on its lowest face on the hull face nearest its
    centre of mass (the lowest-energy rest); a compound likewise on the hull of its parts
    (`compound_hull`) with its own centre of mass. Boxes, cylinders and spheres rest stably in the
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
        return _hull_rest(spec, hull_mesh(spec), None)
    if spec.shape == "compound":
        z, q = _compound_rest(spec)
        return z, q.copy()
    return rest_height(spec), ident


@lru_cache(maxsize=4096)
def _compound_rest(spec: ObjectSpec) -> tuple[float, np.ndarray]:
    """stable_rest_pose of a compound (a frozen, hashable spec), cached: the env asks at every reset."""
    return _hull_rest(spec, compound_hull(spec), object_inertia(spec).com)


def _hull_rest(spec: ObjectSpec, hull: trimesh.Trimesh, com) -> tuple[float, np.ndarray]:
    """Rest on the hull's base if stable, else on the hull face nearest the centre of mass (default: the hull's)."""
    com = np.asarray(hull.center_mass if com is None else com, dtype=float)
    if _rests_on_base(hull, com):
        return rest_height(spec), np.array([1.0, 0.0, 0.0, 0.0])
    dist = np.einsum("ij,ij->i", hull.triangles_center - com, hull.face_normals)
    f = int(np.argmin(dist))
    rot = trimesh.geometry.align_vectors(hull.face_normals[f], np.array([0.0, 0.0, -1.0]))[:3, :3]
    z = support(spec, -rot[2])       # lowest point below the origin once rotated: rest height
    return float(z), _mat_to_quat(rot)


def _rests_on_base(hull: trimesh.Trimesh, com: np.ndarray, tol: float = 1e-6) -> bool:
    """Whether the hull, z up, stands stably on its lowest face: the centre of mass `com` projects inside it."""
    v = hull.vertices
    base = v[v[:, 2] < v[:, 2].min() + tol][:, :2]
    if len(base) < 3:
        return False
    try:
        eq = ConvexHull(base).equations
    except QhullError:      # collinear base points: an edge, not a face
        return False
    return bool(np.all(eq[:, :2] @ com[:2] + eq[:, 2] < -tol))


def object_extent(spec: ObjectSpec) -> np.ndarray:
    """Axis-aligned bounding box size (3,) of the object in its canonical frame, m."""
    e = np.eye(3)
    return np.array([support(spec, e[i]) + support(spec, -e[i]) for i in range(3)])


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
    return support(spec, u)


def _quat_to_mat(q) -> np.ndarray:
    """Rotation matrix of a wxyz quaternion (normalised here)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def hull_points(spec: ObjectSpec, ellipsoid_rings: int, sectors: int = 24) -> np.ndarray | None:
    """Points (object frame, scaled) whose convex hull an engine collides with in place of `spec`.

    A mesh: its hull vertices; an ellipsoid (no engine has one): `ellipsoid_points` with the
    engine's ring count; None for the primitives engines have exactly.
    """
    if spec.shape == "mesh":
        v, _ = convex_hull(spec.mesh_file, spec.size[0])
        return v
    if spec.shape == "ellipsoid":
        return ellipsoid_points(spec.size, ellipsoid_rings, sectors)
    return None
