"""`bgr objects import DIR` and `bgr objects list NAME|DIR`: build and inspect object sets."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

from bgr.cli.flags import non_negative_int, output_folder, positive_int
from bgr.objects.importer import DENSITY, ImportOptions, import_folder
from bgr.objects.library import materialize, object_set
from bgr.objects.mesh import object_extent, object_volume
from bgr.objects.spec import ObjectSpec
from bgr.objects.ycb import ycb_table


def register(sub) -> None:
    p = sub.add_parser("objects", help="import mesh object folders (URDF/OBJ/STL) or list an object set")
    osub = p.add_subparsers(dest="objects_command", required=True)
    imp = osub.add_parser("import", help="decompose a folder of URDF/OBJ/STL objects into convex parts (cached)")
    imp.add_argument("folder", type=Path, help="folder searched recursively for .urdf, .obj and .stl files")
    imp.add_argument("--out", type=Path, default=None,
                     help="cache folder; also gets objects.json so `--objects OUT` works (default: the bgr cache, "
                          "and `--objects FOLDER` finds it there)")
    imp.add_argument("--scale", type=float, default=1.0, help="OBJ/STL units to metres; default: %(default)s")
    imp.add_argument("--density", type=float, default=DENSITY,
                     help="kg/m^3 where a URDF gives no mass; default: %(default)s")
    imp.add_argument("--no-decompose", action="store_true", help="one convex hull per mesh instead of CoACD")
    imp.add_argument("--threshold", type=float, default=0.05, help="CoACD concavity threshold; default: %(default)s")
    imp.add_argument("--max-parts", type=int, default=16, help="CoACD max convex parts; default: %(default)s")
    imp.add_argument("--jobs", type=positive_int, default=1, help="parallel decompositions; default: %(default)s")
    imp.set_defaults(execute=run_import)
    ls = osub.add_parser("list", help="print the objects of a set name or folder")
    ls.add_argument("objects", help="built-in set (default, ycb-proxy, ycb-spherical, random, urdf-blobs) or a folder")
    ls.add_argument("--limit", type=non_negative_int, default=None,
                    help="print the first N objects (default: all, or 50 of a set larger than 100; 0: all)")
    ls.set_defaults(execute=run_list)


def run_import(ns) -> int:
    """`bgr objects import`: import, print the table, say where the cache is."""
    opts = ImportOptions(scale=ns.scale, density=ns.density, decompose=not ns.no_decompose,
                         threshold=ns.threshold, max_parts=ns.max_parts)
    out = output_folder(ns.out)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        specs = import_folder(ns.folder, out, opts, jobs=max(1, ns.jobs))
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    print(object_table(specs))
    where = ns.out if ns.out is not None else "the bgr cache"
    print(f"imported {len(specs)} objects from {ns.folder} into {where}; use --objects "
          f"{ns.out if ns.out is not None else ns.folder}")
    return 0


def run_list(ns) -> int:
    """`bgr objects list`: the set's objects as a table (mesh files written where still lazy)."""
    specs = object_set(ns.objects)
    limit = ns.limit if ns.limit is not None else (50 if len(specs) > 100 else 0)
    shown = specs if limit <= 0 else specs[:limit]
    print(object_table(materialize(shown), notes=_ycb_notes() if ns.objects.startswith("ycb") else None))
    if len(shown) < len(specs):
        print(f"... {len(specs) - len(shown)} more of {len(specs)} (use --limit 0 for all)")
    else:
        print(f"{len(specs)} objects")
    return 0


def _ycb_notes() -> dict[str, str]:
    return {e.name: (f"[mass {e.mass_source}] " if e.mass_source != "calli2015" else "") + e.note for e in ycb_table()}


def object_table(specs: tuple[ObjectSpec, ...], notes: dict[str, str] | None = None) -> str:
    """A fixed-width table: name, shape, parts, mass (g), extents (cm), density (kg/m^3)[, note]."""
    rows = [f"{'name':32s} {'shape':9s} {'parts':>5s} {'mass g':>8s} {'extent cm (x y z)':>20s} {'kg/m^3':>7s}"]
    for o in specs:
        ext = object_extent(o) * 100
        rho = o.mass / object_volume(o)
        n = len(o.parts) if o.shape == "compound" else 1
        row = (f"{o.name[:32]:32s} {o.shape:9s} {n:5d} {o.mass * 1000:8.1f} "
               f"{' '.join(f'{e:5.1f}' for e in ext):>20s} {rho:7.0f}")
        if notes and notes.get(o.name):
            row += f"  {notes[o.name]}"
        rows.append(row)
    return "\n".join(rows)

