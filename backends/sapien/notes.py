"""Where SAPIEN 3 / PhysX differs from the reference semantics for a given scene: warned at build time."""

from __future__ import annotations

import warnings

from bgr.backends.sapien.friction import ROBOT_FRICTION
from bgr.backends.sapien.shapes import ELLIPSOID_RINGS, MAX_HULL_VERTICES
from bgr.objects.mesh import hull_points, part_spec
from bgr.scene import SceneSpec


class SapienFidelityWarning(UserWarning):
    """SAPIEN/PhysX cannot give a bgr semantic exactly for this scene; the message says what differs."""


def engine_notes(scene: SceneSpec) -> list[str]:
    """Differences from the MuJoCo reference that apply to `scene` (empty where SAPIEN is exact)."""
    notes = [
        "contacts are PhysX hard contacts (TGS solver, "
        f"{scene.physics.solver_iterations} position iterations, 1 velocity iteration); "
        f"PhysicsSpec.mujoco_cone={scene.physics.mujoco_cone!r}, mujoco_impratio and mujoco_contact_solref/solimp "
        "have no PhysX counterpart",
    ]
    if scene.physics.restitution > 0:
        notes.append(f"restitution {scene.physics.restitution} acts only above PhysX's bounce threshold (2 m/s "
                     "relative normal speed); slower impacts do not bounce")
    m = max(scene.table.friction, ROBOT_FRICTION)
    low = sorted({o.name for o in scene.objects if 2.0 * o.friction < m})   # see friction.physx_frictions
    if low and scene.robot is not None:
        notes.append(f"objects {low}: friction below half of max(table, robot) friction {m}; PhysX averages pair "
                     "frictions, so their object contacts keep the object's friction but robot-table contacts get "
                     "twice the object's friction instead of the MuJoCo value")
    ellipsoids = sorted({o.name for o in scene.objects if o.shape == "ellipsoid"
                         or (o.shape == "compound" and any(p.shape == "ellipsoid" for p in o.parts))})
    if ellipsoids:
        notes.append(f"objects {ellipsoids}: PhysX has no ellipsoid; they collide as a 218-vertex inscribed convex "
                     "polytope (exact extents along the axes, surface at most 2.1 % inside, 96 % of the volume); "
                     "mass and inertia are the ellipsoid's")
    big = sorted({o.name for o in scene.objects if any(
        q.shape == "mesh" and len(hull_points(q, ELLIPSOID_RINGS)) > MAX_HULL_VERTICES
        for q in ((o,) if o.shape != "compound" else tuple(part_spec(p) for p in o.parts)))})
    if big:
        notes.append(f"objects {big}: convex hulls with more than {MAX_HULL_VERTICES} vertices are simplified by "
                     "PhysX's cooking; their collision surface differs slightly from the hull")
    return notes


def warn_engine_notes(scene: SceneSpec) -> list[str]:
    """Emit one SapienFidelityWarning per note; returns the notes."""
    notes = engine_notes(scene)
    for note in notes:
        warnings.warn(f"SAPIEN backend: {note}", SapienFidelityWarning, stacklevel=3)
    return notes
