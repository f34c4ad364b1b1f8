"""Import folders of URDF, OBJ and STL objects as compound ObjectSpecs of convex parts (`bgr objects import`).

Each source file becomes one object:

- an OBJ or STL (not referenced by a URDF of the folder): the mesh, in metres times `scale`;
- a URDF: the geometry of its one body (every `<collision>` of the link that has geometry, or
  its `<visual>` elements when it has no collision, with a warning): meshes (with their `scale`
  and `<origin>`) and box / cylinder / sphere primitives; its `<inertial><mass>` (else density
  times volume), `<contact><lateral_friction>` and first material colour.

Meshes are split into convex parts by CoACD (`pip install bgr[objects]`); where coacd is absent
or fails on a file, the file's mesh becomes one convex hull, with a warning naming the file.
Parts are written as STL into a cache folder keyed by the content hash of the source file, of
the meshes it references, of the options and of the coacd version: `<cache>/<key>/part_K.stl`
plus `meta.json`, so a folder imports once and later loads are a hash of its files. An object's
mass, without a URDF mass, is `density` times the sum of its parts' volumes (the compound
contract: parts do not overlap; CoACD's hulls overlap by well under 1 % of the volume); the
parts are centred on the object's bounding box, z up as in the file.

Errors (ObjectImportError, a ValueError) name the file and the problem: unreadable mesh, no
triangles, zero volume, not valid XML, no geometry in the URDF, a referenced mesh not found,
several bodies with geometry, a nonpositive mass.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import shutil
import signal
import warnings
import xml.etree.ElementTree as ET
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

from bgr.cache import cache_dir
from bgr.errors import BgrError, UsageError
from bgr.objects.mesh import object_volume, part_rotation, part_spec, support
from bgr.objects.spec import ObjectPart, ObjectSpec

IMPORTER_VERSION = "1"
DENSITY = 500.0                    # kg/m^3, as the default set, for objects without a URDF mass
MESH_SUFFIXES = (".obj", ".stl")
MANIFEST = "objects.json"
_MIN_PART = 1e-6                   # parts below this fraction of the object's volume carry no mass: dropped
_FALLBACK = "using one convex hull"


class ObjectImportError(BgrError, ValueError):
    """A source file that cannot become an object; the message starts with the file."""


@dataclass(frozen=True)
class ImportOptions:
    """How source files become convex parts (all part of the cache key)."""

    scale: float = 1.0             # multiplies OBJ/STL vertices (URDF meshes carry their own scale)
    density: float = DENSITY       # kg/m^3, where a URDF gives no mass
    decompose: bool = True         # CoACD; False: one convex hull per mesh
    threshold: float = 0.05        # CoACD concavity threshold (smaller: more parts)
    max_parts: int = 16            # CoACD max_convex_hull

    def __post_init__(self) -> None:
        if not self.scale > 0 or not self.density > 0:
            raise UsageError(f"--scale and --density must be > 0, got {self.scale}, {self.density}")
        if not 0 < self.threshold <= 1 or self.max_parts < 1:
            raise UsageError(f"--threshold must be in (0, 1] and --max-parts >= 1, got {self.threshold}, "
                             f"{self.max_parts}")


def default_cache() -> Path:
    """Where imports are cached unless `--out` says otherwise: `<bgr cache>/meshes/imported`."""
    return cache_dir("meshes") / "imported"


# ------------------------------------------------------------------ sources
def _urdf_mesh_refs(urdf: Path) -> list[Path]:
    """Mesh files a URDF references (resolved; missing ones are reported when it is imported)."""
    try:
        root = ET.parse(urdf).getroot()
    except (ET.ParseError, OSError):
        return []
    out = []
    for m in root.iter("mesh"):
        p = _resolve(urdf, m.get("filename", ""))
        if p is not None:
            out.append(p.resolve())
    return out


def find_sources(folder: Path) -> list[Path]:
    """URDFs and the OBJ/STL files no URDF of the folder references, sorted; recursive."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ObjectImportError(f"{folder}: not a folder")
    files = sorted(p for p in folder.rglob("*") if p.is_file() and not any(s.startswith(".") for s in p.parts[-1:]))
    urdfs = [p for p in files if p.suffix.lower() == ".urdf"]
    used = {r for u in urdfs for r in _urdf_mesh_refs(u)}
    meshes = [p for p in files if p.suffix.lower() in MESH_SUFFIXES and p.resolve() not in used]
    return sorted(urdfs + meshes)


def _resolve(urdf: Path, filename: str) -> Path | None:
    """A URDF mesh filename: relative to the URDF, file://, or package://PKG/rest (searched upward)."""
    if not filename:
        return None
    if filename.startswith("file://"):
        return Path(filename[len("file://"):])
    if filename.startswith("package://"):
        rest = Path(*Path(filename[len("package://"):]).parts[1:])
        for d in [urdf.parent, *urdf.parent.parents]:
            if (d / rest).is_file():
                return d / rest
        return urdf.parent / rest
    p = Path(filename)
    return p if p.is_absolute() else urdf.parent / p


# ------------------------------------------------------------------ geometry
def _load_mesh(path: Path, what: str) -> trimesh.Trimesh:
    """A triangle mesh from a file, or an error naming it."""
    if not path.is_file():
        raise ObjectImportError(f"{what}: mesh file {path} not found")
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as exc:       # trimesh raises many exception types for unreadable files
        raise ObjectImportError(f"{path}: unreadable mesh ({type(exc).__name__}: {exc})") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0 or len(mesh.vertices) < 4:
        raise ObjectImportError(f"{path}: no triangles read (empty, truncated, points or lines only, or not a mesh)")
    return mesh


def _rpy_matrix(rpy) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _floats(text: str | None, n: int, what: str, default) -> np.ndarray:
    """n numbers from an attribute (one number stands for three where n is 3); `default` if absent."""
    if text is None:
        if default is None:
            raise ObjectImportError(f"{what}: missing")
        return np.asarray(default, dtype=float)
    try:
        v = np.array([float(x) for x in text.split()])
    except ValueError:
        raise ObjectImportError(f"{what}: expected {n} numbers, got {text!r}") from None
    if v.size == 1 and n == 3:
        v = np.repeat(v, 3)
    if v.size != n:
        raise ObjectImportError(f"{what}: expected {n} numbers, got {text!r}")
    if not np.all(np.isfinite(v)):
        raise ObjectImportError(f"{what}: expected finite numbers, got {text!r}")
    return v


def _coacd_version() -> str:
    try:
        from importlib.metadata import version

        return "coacd-" + version("coacd")
    except Exception:       # not installed, or metadata unreadable: the hull fallback
        return "coacd-none"


def _coacd_child(vertices: np.ndarray, faces: np.ndarray, kwargs: dict, conn) -> None:
    """Runs in a child process: CoACD's parts (vertex arrays), or the text of the exception it raised."""
    try:
        import coacd

        coacd.set_log_level("error")
        conn.send([np.asarray(v, float) for v, _ in coacd.run_coacd(coacd.Mesh(vertices, faces), **kwargs)])
    except Exception as exc:       # coacd raises RuntimeError and others from C++
        conn.send(f"{type(exc).__name__}: {exc}")
    finally:
        conn.close()


DECOMPOSE_TIMEOUT_S = 600.0     # a blob takes 1-4 s; CoACD ran for over an hour on a few random_urdfs ones


def run_isolated(target, *args, timeout_s: float | None = None):
    """`target(*args, conn)` in a child process; what it sends back. CoACD's C++ can crash on some meshes
    (a segfault on a few of pybullet's random_urdfs blobs) or never return: in a child, a crash or a run
    past `timeout_s` is a RuntimeError that says so, instead of the end of `bgr` with no message or a hang."""
    ctx = multiprocessing.get_context("forkserver")
    recv, send = ctx.Pipe(duplex=False)
    child = ctx.Process(target=target, args=(*args, send), daemon=True)
    child.start()
    send.close()
    try:
        if not recv.poll(timeout_s):
            child.kill()
            raise RuntimeError(f"the decomposer's process ran past {timeout_s:g} s and was stopped")
        result = recv.recv()
    except EOFError:                # the child died before sending anything
        result = None
    finally:
        recv.close()
        child.join()
    if result is None:
        code = child.exitcode
        how = (f"killed by signal {-code} ({signal.Signals(-code).name})" if code is not None and code < 0
               else f"exit code {code}")
        raise RuntimeError(f"the decomposer's process ended without a result ({how})")
    return result


def _decompose(mesh: trimesh.Trimesh, opts: ImportOptions, source: Path, notes: list[str]) -> list[np.ndarray]:
    """Convex parts of a mesh as vertex arrays: CoACD, or one hull (and a note saying why)."""
    hull = mesh.convex_hull
    if not opts.decompose or (mesh.is_watertight and mesh.volume >= (1.0 - 1e-6) * hull.volume):
        return [np.asarray(hull.vertices)]          # asked for, or already convex: its hull exactly
    try:
        import coacd  # noqa: F401  (run in a child process: run_isolated)
    except ImportError:
        notes.append(f"{source}: coacd is not installed (pip install 'bgr[objects]'); {_FALLBACK}")
        return [np.asarray(hull.vertices)]
    kwargs = dict(threshold=opts.threshold, max_convex_hull=opts.max_parts,
                  preprocess_mode="off" if mesh.is_watertight else "on", resolution=1000,
                  mcts_iterations=50, mcts_nodes=10, mcts_max_depth=2, seed=0)
    try:
        parts = run_isolated(_coacd_child, np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64), kwargs,
                             timeout_s=DECOMPOSE_TIMEOUT_S)
        if isinstance(parts, str):
            raise RuntimeError(parts)
        out = [v for v in parts if len(v) >= 4]
        if not out:
            raise RuntimeError("no part with 4 or more vertices")
        return out
    except RuntimeError as exc:
        notes.append(f"{source}: coacd failed ({exc}); {_FALLBACK}")
        return [np.asarray(hull.vertices)]


def _hull(points: np.ndarray) -> trimesh.Trimesh | None:
    """The convex hull of points, or None where it has no volume (flat, collinear, too few points)."""
    try:
        with np.errstate(invalid="ignore", divide="ignore"):
            h = trimesh.convex.convex_hull(points)
            return h if h.volume > 0 else None
    except Exception:       # qhull on flat or collinear points
        return None


@dataclass
class _Geometry:
    """One object before writing: convex mesh parts (vertices, object frame) and primitive parts."""

    hulls: list[trimesh.Trimesh]
    prims: list[ObjectPart]
    mass: float | None
    friction: float
    rgba: tuple[float, float, float, float]
    notes: list[str]


def _mesh_geometry(path: Path, opts: ImportOptions) -> _Geometry:
    mesh = _load_mesh(path, str(path))
    mesh.apply_scale(opts.scale)
    notes: list[str] = []
    return _Geometry(_hulls_of(mesh, opts, path, notes), [], None, 1.0, (0.6, 0.6, 0.6, 1.0), notes)


def _hulls_of(mesh: trimesh.Trimesh, opts: ImportOptions, path: Path, notes: list[str]) -> list[trimesh.Trimesh]:
    if _hull(mesh.vertices) is None:
        raise ObjectImportError(f"{path}: zero volume (a flat or degenerate mesh)")
    ext = float(mesh.extents.max())
    if ext > 2.0 or ext < 0.005:
        notes.append(f"{path}: {ext:.4g} m across: units may not be metres (try --scale)")
    hulls = [h for h in (_hull(v) for v in _decompose(mesh, opts, path, notes)) if h is not None]
    if not hulls:
        raise ObjectImportError(f"{path}: zero volume (no convex part with volume)")
    total = sum(h.volume for h in hulls)
    kept = [h for h in hulls if h.volume >= _MIN_PART * total]
    if len(kept) < len(hulls):
        notes.append(f"{path}: dropped {len(hulls) - len(kept)} sliver parts (< {_MIN_PART:g} of the volume)")
    return kept


def _urdf_geometry(path: Path, opts: ImportOptions) -> _Geometry:
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ObjectImportError(f"{path}: not valid XML ({exc})") from exc
    if root.tag != "robot":
        raise ObjectImportError(f"{path}: the root element is <{root.tag}>, expected <robot>")
    notes: list[str] = []
    links = root.findall("link")
    if not links:
        raise ObjectImportError(f"{path}: no <link>")
    with_geom = [(ln, "collision") if ln.findall("collision/geometry") else (ln, "visual")
                 for ln in links if ln.findall("collision/geometry") or ln.findall("visual/geometry")]
    if not with_geom:
        raise ObjectImportError(f"{path}: no mesh or primitive geometry in any link's <collision> or <visual>")
    if len(with_geom) > 1:
        names = ", ".join(ln.get("name", "?") for ln, _ in with_geom)
        raise ObjectImportError(f"{path}: geometry in {len(with_geom)} links ({names}); only single-body objects "
                                "are imported")
    link, kind = with_geom[0]
    if kind == "visual":
        notes.append(f"{path}: link {link.get('name')!r} has no <collision>; using its <visual> geometry")
    hulls: list[trimesh.Trimesh] = []
    prims: list[ObjectPart] = []
    for k, el in enumerate(link.findall(kind)):
        geom = el.find("geometry")
        if geom is None or len(geom) == 0:
            continue
        what = f"{path}: link {link.get('name')!r} {kind} {k}"
        origin = el.find("origin")
        xyz = _floats(origin.get("xyz") if origin is not None else None, 3, f"{what} origin xyz", (0, 0, 0))
        rpy = _floats(origin.get("rpy") if origin is not None else None, 3, f"{what} origin rpy", (0, 0, 0))
        rot = _rpy_matrix(rpy)
        g = geom[0]
        if g.tag == "mesh":
            mfile = _resolve(path, g.get("filename", ""))
            if mfile is None:
                raise ObjectImportError(f"{what}: <mesh> without a filename")
            if not mfile.is_file():
                raise ObjectImportError(f"{what}: mesh {g.get('filename')!r} not found (looked for {mfile})")
            mesh = _load_mesh(mfile, what)
            scale = _floats(g.get("scale"), 3, f"{what} mesh scale", (1, 1, 1))
            if np.any(scale <= 0):
                raise ObjectImportError(f"{what} mesh scale: expected three numbers > 0, got {g.get('scale')!r}")
            mesh.vertices = np.asarray(mesh.vertices) * scale
            mesh.apply_transform(np.block([[rot, xyz[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]))
            hulls += _hulls_of(mesh, opts, mfile, notes)
        elif g.tag in ("box", "cylinder", "sphere"):
            prims.append(_urdf_primitive(g, xyz, rot, what))
        else:
            raise ObjectImportError(f"{what}: unsupported geometry <{g.tag}> (mesh, box, cylinder, sphere)")
    if not hulls and not prims:
        raise ObjectImportError(f"{path}: no mesh or primitive geometry in link {link.get('name')!r}")
    mass_el = link.find("inertial/mass")
    mass = None
    if mass_el is not None:
        mass = float(_floats(mass_el.get("value"), 1, f"{path}: <inertial><mass value=...>", None)[0])
        if not mass > 0:
            raise ObjectImportError(f"{path}: mass {mass} must be > 0")
    friction = 1.0
    fr = link.find("contact/lateral_friction")
    if fr is not None:
        friction = float(_floats(fr.get("value"), 1, f"{path}: lateral_friction", (1.0,))[0])
        if friction < 0:
            raise ObjectImportError(f"{path}: lateral_friction {friction} must be >= 0")
    rgba = (0.6, 0.6, 0.6, 1.0)
    col = link.find("visual/material/color")
    if col is not None:
        rgba = tuple(float(x) for x in _floats(col.get("rgba"), 4, f"{path}: material color", rgba))
    return _Geometry(hulls, prims, mass, friction, rgba, notes)


def _urdf_primitive(g: ET.Element, xyz: np.ndarray, rot: np.ndarray, what: str) -> ObjectPart:
    """A URDF box / cylinder / sphere as a compound part (URDF and bgr share the cylinder's z axis)."""
    t = np.eye(4)
    t[:3, :3] = rot
    quat = tuple(float(x) for x in trimesh.transformations.quaternion_from_matrix(t))     # wxyz
    try:
        if g.tag == "box":
            size = tuple(float(x) / 2 for x in _floats(g.get("size"), 3, f"{what} box size", None))
        elif g.tag == "cylinder":
            size = (float(g.get("radius")), float(g.get("length")) / 2)
        else:
            size = (float(g.get("radius")),)
        return ObjectPart(g.tag, size, tuple(float(x) for x in xyz), quat)
    except (TypeError, ValueError) as exc:
        raise ObjectImportError(f"{what}: bad <{g.tag}> ({exc})") from None


def _part_bounds(p: ObjectPart) -> np.ndarray:
    """(2, 3) axis-aligned bounds of a primitive part in the object frame (support function, exact)."""
    r = part_rotation(p)
    spec = part_spec(p)
    e = np.eye(3)
    hi = [float(np.dot(p.pos, e[i])) + support(spec, r.T @ e[i]) for i in range(3)]
    lo = [float(np.dot(p.pos, e[i])) - support(spec, -(r.T @ e[i])) for i in range(3)]
    return np.array([lo, hi])


# ------------------------------------------------------------------ cache
def _file_digest(path: Path) -> str:
    return hashlib.sha1(path.read_bytes()).hexdigest()


def source_key(path: Path, opts: ImportOptions) -> str:
    """Cache key of one source: its bytes, the meshes it references, the options and coacd's version."""
    h = hashlib.sha1(f"bgr-import:{IMPORTER_VERSION}:{_coacd_version()}:{json.dumps(asdict(opts))}".encode())
    h.update(_file_digest(path).encode())
    if path.suffix.lower() == ".urdf":
        for ref in _urdf_mesh_refs(path):
            h.update(_file_digest(ref).encode() if ref.is_file() else b"missing")
    return h.hexdigest()[:16]


def _write_entry(path: Path, name: str, opts: ImportOptions, folder: Path) -> dict:
    """Decompose one source and write its parts and meta.json into `folder` (a fresh directory)."""
    geo = _urdf_geometry(path, opts) if path.suffix.lower() == ".urdf" else _mesh_geometry(path, opts)
    bounds = [h.bounds for h in geo.hulls] + [_part_bounds(p) for p in geo.prims]
    lo = np.min([b[0] for b in bounds], axis=0)
    hi = np.max([b[1] for b in bounds], axis=0)
    centre = (lo + hi) / 2
    parts, volume = [], 0.0
    for k, h in enumerate(geo.hulls):
        h = h.copy()
        h.apply_translation(-centre)
        (folder / f"part_{k}.stl").write_bytes(trimesh.exchange.stl.export_stl(h))
        parts.append({"shape": "mesh", "file": f"part_{k}.stl"})
        volume += float(h.volume)

    for p in geo.prims:
        parts.append({"shape": p.shape, "size": list(p.size), "pos": list(np.asarray(p.pos) - centre),
                      "quat": list(p.quat)})
        volume += object_volume(part_spec(p))
    mass = geo.mass if geo.mass is not None else opts.density * volume
    meta = {"name": name, "source": str(path), "mass": mass, "mass_from": "urdf" if geo.mass is not None else
            "density", "volume": volume, "friction": geo.friction, "rgba": list(geo.rgba), "parts": parts,
            "decomposition": "hull" if (not opts.decompose or any(_FALLBACK in n for n in geo.notes))
            else "coacd", "notes": geo.notes}
    (folder / "meta.json").write_text(json.dumps(meta, indent=1))
    return meta


def _import_one(args) -> tuple[dict, bool]:
    """(meta, fresh) of one source, from the cache or decomposed into it (atomic directory rename)."""
    path, name, opts, cache = args
    key = source_key(path, opts)
    final = cache / key
    if (final / "meta.json").is_file():
        meta = json.loads((final / "meta.json").read_text())
        meta["name"] = name
        return {**meta, "dir": str(final)}, False
    tmp = cache / f".tmp-{key}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        meta = _write_entry(path, name, opts, tmp)
        try:
            os.rename(tmp, final)
        except OSError:             # another process wrote the same key first: use theirs
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {**meta, "dir": str(final)}, True


def spec_from_meta(meta: dict, base: Path) -> ObjectSpec:
    """The compound ObjectSpec of an import entry; part files relative to `base`."""
    parts = []
    for p in meta["parts"]:
        if p["shape"] == "mesh":
            parts.append(ObjectPart("mesh", (1.0,), mesh_file=(base / p["file"]).resolve()))
        else:
            parts.append(ObjectPart(p["shape"], tuple(p["size"]), tuple(p["pos"]), tuple(p["quat"])))
    return ObjectSpec(meta["name"], "compound", (1.0,), mass=float(meta["mass"]), friction=float(meta["friction"]),
                      rgba=tuple(meta["rgba"]), parts=tuple(parts))


def _names(sources: list[Path], folder: Path) -> list[str]:
    """Object names: file stems, or relative paths without suffix where stems repeat."""
    stems = [s.stem for s in sources]
    if len(set(stems)) == len(stems):
        return stems
    return [s.relative_to(folder).with_suffix("").as_posix() for s in sources]


def import_folder(folder: str | Path, out: str | Path | None = None, opts: ImportOptions = ImportOptions(),
                  jobs: int = 1, exclude: tuple[str, ...] = ()) -> tuple[ObjectSpec, ...]:
    """Import every URDF/OBJ/STL object of `folder` (recursive) into the cache; return their specs.

    `out`: the cache folder (default `default_cache()`); with `out` given, `out/objects.json`
    lists this folder's objects too, so `--objects OUT` loads them without the sources. `jobs`
    decompositions run in parallel processes. Warnings (coacd absent or failed, visual geometry
    used, odd units) are issued once, when a file is first decomposed. `exclude`: source files left
    out by their path relative to `folder` (a set's known-broken files, named by the caller).
    """
    folder = Path(folder).expanduser()
    sources = [s for s in find_sources(folder) if s.relative_to(folder).as_posix() not in exclude]
    if not sources:
        raise ObjectImportError(f"{folder}: no .urdf, .obj or .stl file")
    cache = Path(out).expanduser() if out is not None else default_cache()
    cache.mkdir(parents=True, exist_ok=True)
    work = [(s, n, opts, cache) for s, n in zip(sources, _names(sources, folder))]
    if jobs > 1 and len(work) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            results = list(pool.map(_import_one, work))
    else:
        results = [_import_one(w) for w in work]
    for meta, fresh in results:
        if fresh:
            for note in meta["notes"]:
                warnings.warn(note, stacklevel=2)
    specs = tuple(spec_from_meta(m, Path(m["dir"])) for m, _ in results)
    if out is not None:
        entries = [{**{k: v for k, v in m.items() if k != "dir"},
                    "parts": [{**p, "file": os.path.relpath(Path(m["dir"]) / p["file"], cache)} if "file" in p else p
                              for p in m["parts"]]} for m, _ in results]
        tmp = cache / f".{MANIFEST}.tmp{os.getpid()}"
        tmp.write_text(json.dumps({"bgr_objects": 1, "folder": str(folder), "objects": entries}, indent=1))
        os.replace(tmp, cache / MANIFEST)
    return specs


def is_cached(folder: str | Path, opts: ImportOptions = ImportOptions(), exclude: tuple[str, ...] = ()) -> bool:
    """Whether every object of `folder` is already in the default cache (an import only hashes files)."""
    cache, folder = default_cache(), Path(folder)
    return all((cache / source_key(s, opts) / "meta.json").is_file() for s in find_sources(folder)
               if s.relative_to(folder).as_posix() not in exclude)


def read_manifest(folder: str | Path) -> tuple[ObjectSpec, ...]:
    """The objects an `import --out FOLDER` listed in FOLDER/objects.json."""
    path = Path(folder) / MANIFEST
    try:
        data = json.loads(path.read_text())
        return tuple(spec_from_meta(m, path.parent) for m in data["objects"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ObjectImportError(f"{path}: not a bgr objects manifest ({type(exc).__name__}: {exc})") from exc


def load_folder(folder: str | Path) -> tuple[ObjectSpec, ...]:
    """`--objects DIR`: an import output (DIR/objects.json) or a source folder, imported and cached."""
    folder = Path(folder).expanduser()
    if (folder / MANIFEST).is_file():
        return read_manifest(folder)
    return import_folder(folder)
