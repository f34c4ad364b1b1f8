"""The default procedural object set and the pure sampler of per-world object randomisation.

Objects span 3 to 12 cm overall extent (graspable by a human-sized hand). Mesh objects are
generated procedurally with trimesh and written once, deterministically, into a cache folder
(`$BGR_CACHE_DIR/meshes`, default `~/.cache/bgr/meshes`), so `ObjectSpec` stays the only
description: every backend reads `mesh_file` the same way.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import trimesh

from bgr.objects.mesh import object_volume
from bgr.objects.spec import ObjectSpec

DENSITY = 500.0          # kg/m^3: light household objects (hollow containers, wood, plastic)
MASS_RANGE = (0.03, 0.5)  # kg, clip of the density-derived default masses


def cache_dir() -> Path:
    """Folder that holds the generated mesh files (created on demand)."""
    root = Path(os.environ.get("BGR_CACHE_DIR", Path.home() / ".cache" / "bgr"))
    d = root / "meshes"
    d.mkdir(parents=True, exist_ok=True)
    return d


def _write_mesh(name: str, mesh: trimesh.Trimesh) -> Path:
    """Write `mesh` (recentred on its bounding-box centre) as STL into the cache, named by content hash."""
    mesh = mesh.convex_hull
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    data = trimesh.exchange.stl.export_stl(mesh)
    digest = hashlib.sha1(data).hexdigest()[:12]
    path = cache_dir() / f"{name}_{digest}.stl"
    if not path.exists():
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_bytes(data)
        os.replace(tmp, path)   # atomic: parallel workers may generate the same file
    return path


def _rest_on_stable_face(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Rotate a convex mesh so it lies on the face nearest its centre of mass (its lowest, stable, rest).

    The face whose plane is closest to the centre of mass is the global minimum of potential energy
    over resting faces, so the canonical pose (z up) is a stable rest on a flat table.
    """
    com = mesh.center_mass
    dist = np.einsum("ij,ij->i", mesh.triangles_center - com, mesh.face_normals)
    n = mesh.face_normals[int(np.argmin(dist))]
    rot = trimesh.geometry.align_vectors(n, np.array([0.0, 0.0, -1.0]))
    out = mesh.copy()
    out.apply_transform(rot)
    return out


def _polyhedron(seed: int, radius: float, n: int) -> trimesh.Trimesh:
    """Convex hull of `n` points on a slightly squashed sphere (a pebble-like polyhedron), at stable rest."""
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    p *= radius * np.array([1.0, 0.85, 0.7])
    return _rest_on_stable_face(trimesh.convex.convex_hull(p))


def _mug() -> trimesh.Trimesh:
    """Hull of a mug: a cylinder (r 4 cm, h 9 cm) with a side handle."""
    body = trimesh.creation.cylinder(radius=0.04, height=0.09, sections=32)
    handle = trimesh.creation.box(extents=(0.025, 0.012, 0.06))
    handle.apply_translation((0.05, 0.0, 0.0))
    return trimesh.util.concatenate([body, handle]).convex_hull


def _prism(sides: int, radius: float, height: float) -> trimesh.Trimesh:
    """A regular `sides`-gon prism, axis z."""
    return trimesh.creation.cylinder(radius=radius, height=height, sections=sides)


def _frustum(r_bottom: float, r_top: float, height: float) -> trimesh.Trimesh:
    """A truncated cone (bottle / cup shape), axis z."""
    a = np.linspace(0.0, 2 * np.pi, 32, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a)], axis=1)
    bot = np.column_stack([r_bottom * ring, np.full(len(a), -height / 2)])
    top = np.column_stack([r_top * ring, np.full(len(a), height / 2)])
    return trimesh.convex.convex_hull(np.vstack([bot, top]))


def _wedge() -> trimesh.Trimesh:
    """A triangular wedge (door-stop), 8 x 5 x 4 cm."""
    pts = np.array([[0, 0, 0], [0.08, 0, 0], [0, 0.05, 0], [0.08, 0.05, 0], [0, 0, 0.04], [0, 0.05, 0.04]])
    return trimesh.convex.convex_hull(pts)


RED, GREEN, BLUE = (0.8, 0.3, 0.2, 1.0), (0.3, 0.7, 0.3, 1.0), (0.2, 0.4, 0.8, 1.0)
YELLOW, GREY = (0.9, 0.8, 0.2, 1.0), (0.6, 0.6, 0.6, 1.0)

# (name, shape, size in ObjectSpec conventions, rgba): boxes by half extents, cylinders and capsules by
# (radius, half length), spheres by radius, ellipsoids by semi-axes.
_PRIMITIVES = (
    ("cube_5", "box", (0.025, 0.025, 0.025), RED),
    ("box_4x6x8", "box", (0.02, 0.03, 0.04), RED),
    ("box_flat_10x6x3", "box", (0.05, 0.03, 0.015), RED),
    ("box_bar_3x3x11", "box", (0.015, 0.015, 0.055), RED),
    ("box_7x7x4", "box", (0.035, 0.035, 0.02), RED),
    ("can_r33_h12", "cylinder", (0.033, 0.06), GREEN),
    ("cyl_r4_h4", "cylinder", (0.04, 0.02), GREEN),
    ("cyl_r16_h10", "cylinder", (0.016, 0.05), GREEN),
    ("puck_r5_h3", "cylinder", (0.05, 0.015), GREEN),
    ("sphere_r20", "sphere", (0.02,), BLUE),
    ("sphere_r30", "sphere", (0.03,), BLUE),
    ("sphere_r40", "sphere", (0.04,), BLUE),
    ("sphere_r50", "sphere", (0.05,), BLUE),
    ("capsule_r2_h3", "capsule", (0.02, 0.03), YELLOW),
    ("capsule_r25_h2", "capsule", (0.025, 0.02), YELLOW),
    ("capsule_r15_h4", "capsule", (0.015, 0.04), YELLOW),
    ("ellipsoid_3x2x2", "ellipsoid", (0.03, 0.02, 0.02), YELLOW),
    ("ellipsoid_4x3x25", "ellipsoid", (0.04, 0.03, 0.025), YELLOW),
    ("ellipsoid_4x25x25", "ellipsoid", (0.04, 0.025, 0.025), YELLOW),
)


def _meshes() -> tuple[tuple[str, trimesh.Trimesh], ...]:
    return (
        ("pebble", _polyhedron(7, 0.035, 40)),
        ("mug_hull", _mug()),
        ("hex_prism", _prism(6, 0.03, 0.08)),
        ("bottle_frustum", _frustum(0.035, 0.022, 0.11)),
        ("wedge", _wedge()),
        ("pebble_small", _polyhedron(11, 0.022, 24)),
    )


def default_objects() -> tuple[ObjectSpec, ...]:
    """The default training set: 25 objects (boxes, cylinders, spheres, capsules, ellipsoids, 6 meshes).

    Masses follow from a uniform density of DENSITY (clipped to MASS_RANGE). Every object but the
    capsules rests stably in its canonical pose; `bgr.objects.mesh.stable_rest_pose` lays those down.
    """
    specs = [ObjectSpec(name, shape, size, rgba=rgba) for name, shape, size, rgba in _PRIMITIVES]
    specs += [ObjectSpec(name, "mesh", (1.0,), mesh_file=_write_mesh(name, mesh), rgba=GREY) for name, mesh in _meshes()]
    return tuple(replace(o, mass=float(np.clip(DENSITY * object_volume(o), *MASS_RANGE))) for o in specs)


OBJECT_SETS = {"default": default_objects}


def object_set(name: str) -> tuple[ObjectSpec, ...]:
    """A built-in object set by name (`--objects NAME`)."""
    if name not in OBJECT_SETS:
        raise ValueError(f"--objects: unknown object set {name!r}; built-in sets: {', '.join(sorted(OBJECT_SETS))}")
    return OBJECT_SETS[name]()


# ------------------------------------------------------------------ randomisation
@dataclass(frozen=True)
class ObjectRandomization:
    """Per-episode object randomisation: which object, uniform scale, mass factor, friction."""

    mass_factor: tuple[float, float] = (0.7, 1.3)      # multiplies the (scaled) spec mass
    friction: tuple[float, float] = (0.6, 1.2)         # sliding friction coefficient, uniform
    scales: tuple[float, ...] = (0.9, 1.0, 1.1)        # uniform scale choices

    def __post_init__(self) -> None:
        lo, hi = self.mass_factor
        if not 0 < lo <= hi:
            raise ValueError(f"ObjectRandomization.mass_factor: expected 0 < lo <= hi, got {self.mass_factor}")
        lo, hi = self.friction
        if not 0 <= lo <= hi:
            raise ValueError(f"ObjectRandomization.friction: expected 0 <= lo <= hi, got {self.friction}")
        if not self.scales or any(s <= 0 for s in self.scales):
            raise ValueError(f"ObjectRandomization.scales: expected positive choices, got {self.scales}")


@dataclass(frozen=True)
class ObjectParams:
    """Sampled parameters of n worlds' objects; arrays of shape (n,)."""

    object_index: np.ndarray   # int, into the base spec tuple
    scale: np.ndarray          # uniform scale
    mass: np.ndarray           # kg, after scaling (volume) and the mass factor
    friction: np.ndarray


def sample_object_params(
    rng: np.random.Generator, n: int, base_specs: tuple[ObjectSpec, ...], randomization: ObjectRandomization
) -> ObjectParams:
    """Draw n objects uniformly from `base_specs` with random scale, mass factor and friction."""
    if not base_specs:
        raise ValueError("sample_object_params: base_specs is empty")
    idx = rng.integers(0, len(base_specs), size=n)
    scale = rng.choice(np.asarray(randomization.scales, dtype=float), size=n)
    base_mass = np.array([s.mass for s in base_specs])[idx]
    mass = base_mass * scale**3 * rng.uniform(*randomization.mass_factor, size=n)
    friction = rng.uniform(*randomization.friction, size=n)
    return ObjectParams(object_index=idx, scale=scale, mass=mass, friction=friction)
