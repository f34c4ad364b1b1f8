"""ObjectSpec and TableSpec as PhysX collision shapes and mass properties (PhysX capsules/cylinders lie along x).

A compound object is one rigid body with a shape per part, each at the part's pose; its mass,
centre of mass and inertia are set explicitly (bgr.objects.mesh sums the parts at one density).
"""

from __future__ import annotations

import numpy as np
import sapien
from sapien import physx

from bgr.objects.mesh import hull_points, object_inertia, part_spec
from bgr.objects.spec import ObjectSpec
from bgr.scene import TableSpec

# PhysX capsules and SAPIEN cylinders have their axis along local x; bgr's canonical axis is z.
# A +90 degree turn about y maps the shape's x axis onto the object's z axis.
X_TO_Z = sapien.Pose(q=[np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0])

# PhysX cooks convex meshes with at most 255 vertices (it simplifies larger hulls).
MAX_HULL_VERTICES = 255


# PhysX has no ellipsoid; with 10 rings and 24 sectors (bgr.objects.mesh.ellipsoid_points) its
# convex hull has 218 vertices (under the 255-vertex cap), the extents along x, y, z are exact and
# its faces lie at most 2.1 % inside the surface (96 % of the volume).
ELLIPSOID_RINGS = 10


def object_shapes(spec: ObjectSpec, material: physx.PhysxMaterial) -> list[physx.PhysxCollisionShape]:
    """Collision shapes of `spec` in its canonical frame (cylinder/capsule axis z, sizes as in bgr.objects.spec).

    One shape for a plain object; one per part, at the part's pose, for a compound.
    """
    if spec.shape == "compound":
        shapes = []
        for part in spec.world_parts():
            q = np.asarray(part.quat, dtype=np.float64)
            pose = sapien.Pose(p=np.asarray(part.pos, dtype=np.float32), q=(q / np.linalg.norm(q)).astype(np.float32))
            for shape in object_shapes(part_spec(part), material):
                shape.set_local_pose(pose * shape.get_local_pose())
                shapes.append(shape)
        return shapes
    s = spec.size
    if spec.shape == "box":
        shape = physx.PhysxCollisionShapeBox(np.array(s, dtype=np.float32), material)
    elif spec.shape == "sphere":
        shape = physx.PhysxCollisionShapeSphere(float(s[0]), material)
    elif spec.shape == "cylinder":
        shape = physx.PhysxCollisionShapeCylinder(float(s[0]), float(s[1]), material)
        shape.set_local_pose(X_TO_Z)
    elif spec.shape == "capsule":
        shape = physx.PhysxCollisionShapeCapsule(float(s[0]), float(s[1]), material)
        shape.set_local_pose(X_TO_Z)
    elif spec.shape in ("ellipsoid", "mesh"):
        verts = hull_points(spec, ELLIPSOID_RINGS).astype(np.float32)
        shape = physx.PhysxCollisionShapeConvexMesh(verts, np.ones(3, dtype=np.float32), material)
    else:  # ObjectSpec validates shapes; a new shape must be added here explicitly
        raise ValueError(f"object {spec.name!r}: shape {spec.shape!r} has no SAPIEN collision shape")
    return [shape]


def set_mass_properties(body: physx.PhysxRigidBodyComponent, spec: ObjectSpec) -> None:
    """Mass, centre of mass and principal inertia of the solid object (closed forms from bgr.objects.mesh)."""
    inertia = object_inertia(spec)
    body.set_mass(float(spec.mass))
    body.set_cmass_local_pose(sapien.Pose(p=np.asarray(inertia.com, dtype=np.float32),
                                          q=np.asarray(inertia.quat, dtype=np.float32)))
    body.set_inertia(np.asarray(inertia.moments, dtype=np.float32))


def table_pose(table: TableSpec) -> sapien.Pose:
    """Pose of the table box centre: its top face passes through `top_center`, pitched about world y."""
    half = 0.5 * table.pitch
    q = np.array([np.cos(half), 0.0, np.sin(half), 0.0])
    up = np.array([np.sin(table.pitch), 0.0, np.cos(table.pitch)])   # R_y(pitch) @ (0, 0, 1)
    center = np.asarray(table.top_center, dtype=float) - table.half_extents[2] * up
    return sapien.Pose(p=center.astype(np.float32), q=q.astype(np.float32))
