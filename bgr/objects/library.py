"""Object sets by name or folder (`--objects NAME|DIR`), the default set, and `materialize`.

Built-in sets: "default" (25 primitives and meshes, below), "ycb-proxy" (the 78 YCB objects as
primitives and compounds, `bgr.objects.ycb`), "ycb-spherical" (its 10 near-spherical objects, for
the dynamic protocol), "random" (3000 procedural shapes, `bgr.objects.procedural`) and
"urdf-blobs" (pybullet's 1000 random_urdfs blobs, imported). The last two are held out from
training. `object_mixture` builds a weighted training mixture of sets (`ycb-proxy:2,default:1`). A folder is
a set of imported URDF/OBJ/STL objects (`bgr.objects.importer`), decomposed once and cached.

The default set's objects span 3 to 12 cm overall extent (graspable by a human-sized hand). Mesh
objects are generated procedurally with trimesh and written once, deterministically, into a cache
folder (`<bgr cache>/meshes`, see bgr.cache), so `ObjectSpec` stays the only
description: every backend reads `mesh_file` the same way. The "random" set writes its mesh
files lazily: call `materialize(objects)` on the objects you hand to a backend.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import trimesh

from bgr.cache import cache_dir
from bgr.errors import UsageError
from bgr.objects.importer import load_folder
from bgr.objects.mesh import object_volume
from bgr.objects.procedural import is_procedural, random_objects, write_mesh
from bgr.objects.spec import ObjectSpec
from bgr.objects.ycb import ycb_objects, ycb_spherical
from bgr.objects.importer import default_cache, import_folder, is_cached

DENSITY = 500.0          # kg/m^3: light household objects (hollow containers, wood, plastic)
MASS_RANGE = (0.03, 0.5)  # kg, clip of the density-derived default masses


def _write_mesh(name: str, mesh: trimesh.Trimesh) -> Path:
    """Write `mesh` (recentred on its bounding-box centre) as STL into the cache, named by content hash."""
    mesh = mesh.convex_hull
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    data = trimesh.exchange.stl.export_stl(mesh)
    digest = hashlib.sha1(data).hexdigest()[:12]
    path = cache_dir("meshes") / f"{name}_{digest}.stl"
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


def _ycb_proxy() -> tuple[ObjectSpec, ...]:
    return ycb_objects()


def _ycb_spherical() -> tuple[ObjectSpec, ...]:
    return ycb_spherical()


def _random() -> tuple[ObjectSpec, ...]:
    return random_objects()


def urdf_blobs_folder() -> Path:
    """pybullet_data's `random_urdfs` (1000 blob meshes with URDFs), located without importing the engine."""
    import importlib.util

    spec = importlib.util.find_spec("pybullet_data")
    if spec is None or not spec.submodule_search_locations:
        raise ValueError("--objects urdf-blobs: the set is built from pybullet's bundled random_urdfs; "
                         "install pybullet (pip install 'bgr[pybullet]')")
    folder = Path(list(spec.submodule_search_locations)[0]) / "random_urdfs"
    if not folder.is_dir():
        raise ValueError(f"--objects urdf-blobs: {folder} not found in the installed pybullet_data")
    return folder


# random_urdfs files that are not objects: left out of urdf-blobs, each with the reason.
BROKEN_BLOBS = {"168/168.urdf": "its mesh 168.obj has NaN vertices"}


def _urdf_blobs() -> tuple[ObjectSpec, ...]:
    """The 999 valid blobs of pybullet_data/random_urdfs (BROKEN_BLOBS left out), imported with CoACD once
    and cached (the first use decomposes every mesh: tens of minutes on two cores; later uses hash the files)."""
    import sys

    folder, broken = urdf_blobs_folder(), tuple(BROKEN_BLOBS)
    if not is_cached(folder, exclude=broken):
        print(f"bgr: importing the urdf-blobs set from {folder} into {default_cache()} (once; tens of minutes; "
              f"left out: {', '.join(f'{k} ({v})' for k, v in BROKEN_BLOBS.items())})", file=sys.stderr, flush=True)
    return tuple(replace(o, name=f"blob_{o.name}") for o in import_folder(folder, exclude=broken))


OBJECT_SETS = {"default": default_objects, "ycb-proxy": _ycb_proxy, "ycb-spherical": _ycb_spherical,
               "random": _random, "urdf-blobs": _urdf_blobs}
# Sets kept for measuring generalisation: evaluated, never trained on (`bgr train|distill` refuse them).
HELD_OUT_SETS = ("random", "urdf-blobs")


def object_set(name_or_dir: str | Path | Iterable[ObjectSpec]) -> tuple[ObjectSpec, ...]:
    """The objects of `--objects NAME|DIR`: a built-in set by name, or a folder of imported objects.

    A folder is either the output of `bgr objects import` (it holds `objects.json`) or a folder of
    URDF/OBJ/STL files, imported here on first use into the cache (`importer.import_folder`,
    keyed by file contents, so later calls only hash the files). A tuple of ObjectSpec is returned
    as it is. Mesh files of the "random" set are not written yet: `materialize` the objects a
    scene uses before building a backend.
    """
    if isinstance(name_or_dir, (str, Path)):
        key = str(name_or_dir)
        if key in OBJECT_SETS:
            return OBJECT_SETS[key]()
        path = Path(name_or_dir).expanduser()
        if path.is_dir():
            return load_folder(path)
        raise UsageError(f"--objects: {key!r} is neither a built-in object set ({', '.join(sorted(OBJECT_SETS))}) "
                         f"nor a folder")
    specs = tuple(name_or_dir)
    if not specs or not all(isinstance(o, ObjectSpec) for o in specs):
        raise UsageError("--objects: expected a set name, a folder or a non-empty sequence of ObjectSpec")
    return specs


def mesh_files(spec: ObjectSpec) -> tuple[Path, ...]:
    """Every mesh file an object needs (its own, or its mesh parts')."""
    if spec.shape == "mesh":
        return (Path(spec.mesh_file),)
    return tuple(Path(p.mesh_file) for p in spec.parts if p.mesh_file is not None)


def materialize(specs: Iterable[ObjectSpec]) -> tuple[ObjectSpec, ...]:
    """Make sure every mesh file of `specs` exists, writing lazily generated ones; returns the specs.

    Procedural meshes (the "random" set) are written on first use from the seed and index their
    file name holds (`procedural.write_mesh`, atomic). Any other missing mesh file is an error
    naming the object and the file. Cheap when everything exists (one stat per file), so call it
    on whatever objects go into a scene: `GraspLiftEnv(..., objects=materialize(objs))`.
    """

    specs = tuple(specs)
    for o in specs:
        for path in mesh_files(o):
            if path.is_file():
                continue
            if is_procedural(path):
                write_mesh(path)
            else:
                raise FileNotFoundError(f"object {o.name!r}: mesh file {path} not found")
    return specs


@dataclass(frozen=True)
class ObjectMixture:
    """A training distribution over object sets: `ycb-proxy,default` or `ycb-proxy:3,default:1`.

    `objects` is the union of the sets in order; `group[i]` the set of object i; `weights` the share
    of episodes each set gets (normalised when drawn), split evenly over its objects and scales by
    the task's `ObjectDeck`.
    """

    sets: tuple[str, ...]
    weights: tuple[float, ...]
    objects: tuple[ObjectSpec, ...]
    group: tuple[int, ...]

    def describe(self) -> str:
        total = sum(self.weights)
        return ", ".join(f"{name} ({sum(g == k for g in self.group)} objects, {100 * w / total:.0f} % of episodes)"
                         for k, (name, w) in enumerate(zip(self.sets, self.weights)))


def parse_mixture_text(text: str) -> tuple[tuple[str, float], ...]:
    """`SET[:WEIGHT],SET[:WEIGHT],...` -> ((set, weight), ...); a single set name or folder as it is."""
    text = str(text).strip()
    if not text:
        raise UsageError("--objects: expected an object set name, a folder or a mixture such as ycb-proxy:3,default:1")
    if text in OBJECT_SETS or Path(text).expanduser().is_dir():
        return ((text, 1.0),)
    items = []
    for item in text.split(","):
        name, sep, weight = item.strip().rpartition(":")
        if not sep:
            name, w = weight, 1.0
        else:
            try:
                w = float(weight)
            except ValueError:
                raise UsageError(f"--objects {text!r}: item {item!r}: the weight after ':' must be a number") from None
            if not np.isfinite(w) or w <= 0:
                raise UsageError(f"--objects {text!r}: item {item!r}: the weight must be finite and > 0")
        if not name:
            raise UsageError(f"--objects {text!r}: an item names no object set")
        items.append((name, w))
    names = [n for n, _ in items]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise UsageError(f"--objects {text!r}: {', '.join(repeated)} named more than once (give one weight instead)")
    return tuple(items)


def object_mixture(text: str, *, training: bool = False) -> ObjectMixture:
    """The ObjectMixture of `--objects TEXT`; `training` refuses the held-out sets (HELD_OUT_SETS)."""
    items = parse_mixture_text(text)
    if training:
        held = [n for n, _ in items if n in HELD_OUT_SETS or Path(n).name in HELD_OUT_SETS]
        if held:
            raise UsageError(f"--objects {text!r}: {', '.join(held)} is held out for evaluation (never trained on: "
                             f"{', '.join(HELD_OUT_SETS)}); train on default, ycb-proxy or a folder of your own")
    objects, group = [], []
    for k, (name, _) in enumerate(items):
        specs = object_set(name)
        objects += specs
        group += [k] * len(specs)
    names = [o.name for o in objects]
    clash = sorted({n for n in names if names.count(n) > 1})
    if clash and len(items) > 1:
        raise UsageError(f"--objects {text!r}: the sets share object names ({', '.join(clash[:5])}); a mixture needs "
                         "distinct objects")
    return ObjectMixture(tuple(n for n, _ in items), tuple(w for _, w in items), tuple(objects), tuple(group))
