"""Build the MuJoCo model of one world: robot (from its URDF), table, one free object, actuators, sensors.

Every world of a batch runs a model compiled here. Variants (which object, at which scale) differ
only in parameters, never in MjData layout, so `mujoco.batch.Batch.set_models` accepts any mix of
them. The layout depends on the geom count and on the bounding-volume hierarchy, whose size is
2 F - 1 nodes for a mesh of F triangles. Every variant therefore reserves the same `ObjectSlots`:
K geoms in the object body (the most parts of any object; unused ones are disabled), M mesh
assets for the object's mesh parts (unused ones are 4-triangle fillers) and one pad mesh whose
triangle count brings the total to the same F for every variant. A variant holds only its own
object's meshes, so compiling one costs the same whatever the number of objects in the scene.

Semantics given here (see backends/base.py):
- joint j is driven by a "general" actuator, force = g ctrl + b1 q + b2 qd with g = kp, b1 = -kp,
  b2 = -kd, so ctrl = q_cmd + (kd / kp) qd_cmd gives tau = kp (q_cmd - q) + kd (qd_cmd - qd)
  (the backend maps commands to ctrl, and handles kp = 0);
- gravity compensation: every robot body has gravcomp = 1 and every actuated joint
  actuatorgravcomp = true, so the robot's own gravity torque is added to the actuator force and
  the total, PD + tau_g, is clipped at the joint to the spec's effort (the joint's actuatorfrcrange);
- the object body carries mass, centre of mass and principal inertia from `bgr.objects.mesh`
  (explicit: for a compound, the sum over its parts at one density);
- every object geom (one per part of a compound) has contact priority 1: its friction is the
  friction of all its contacts;
- one contact sensor per hand contact link counts that link's contacts with the object body;
- obstacles (SceneSpec.obstacles) are mocap bodies, moved per world through mocap_pos/mocap_quat (no
  recompile), each with a contact sensor counting its contacts with the robot's subtree;
- a socket (SceneSpec.socket) is frictionloss on the object's free-joint dofs: Coulomb friction of
  `torque` about the body z axis (the bulb's axis; upright objects keep body z = world z) and of
  `hold_force` / `hold_torque` on the other five dofs, which keeps the bulb seated; the bulb does not
  collide with the table (the socket carries it), so the set torque is all that resists turning.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from bgr.objects.mesh import convex_hull, object_inertia, rest_height
from bgr.objects.spec import ObjectPart, ObjectSpec
from bgr.scene import SceneSpec

OBJECT_BODY = "bgr_object"
OBJECT_GEOM = "bgr_object_geom"
OBJECT_JOINT = "bgr_object_free"
TABLE_GEOM = "bgr_table"
MOUNT_FRAME = "bgr_mount"
MESH_STORE = "bgr_mesh_store"
OBJECT_ANCHOR = "bgr_object_anchor"

_GEOM_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID,
    "mesh": mujoco.mjtGeom.mjGEOM_MESH,
}


OBSTACLE_BODY = "bgr_obstacle"


def obstacle_body_name(k: int) -> str:
    return f"{OBSTACLE_BODY}_{k}"


def obstacle_sensor_name(k: int) -> str:
    return f"bgr_obstacle_contact_{k}"


def contact_sensor_name(link: str) -> str:
    return f"bgr_contact_{link}"


def object_geom_name(slot: int) -> str:
    """Name of the object body's geom `slot` (slot 0 keeps the historic name)."""
    return OBJECT_GEOM if slot == 0 else f"{OBJECT_GEOM}_{slot}"


def mesh_asset_name(slot: int) -> str:
    """Name of mesh asset `slot` of a variant (slots 0..M-1: the object's mesh parts in order; M: the pad)."""
    return f"bgr_objmesh_{slot}"


def object_parts(obj: ObjectSpec) -> tuple[ObjectPart, ...]:
    """The convex pieces of an object, object frame, at its scale: one for a plain shape, the parts of a compound."""
    if obj.shape == "compound":
        return obj.world_parts()
    return (ObjectPart(obj.shape, tuple(obj.size), mesh_file=obj.mesh_file),)


def _mesh_faces(part: ObjectPart) -> int:
    """Triangles of a mesh part's convex hull (its MuJoCo asset), independent of scale."""
    return len(convex_hull(part.mesh_file, 1.0)[1])


FILLER_FACES = 4     # an unused mesh slot holds a tetrahedron
UNUSED_SLOT_CONTYPE = 1 << 30     # contype of unused object geom slots (see _add_object); no conaffinity has it


@dataclass(frozen=True)
class ObjectSlots:
    """What every variant of a scene reserves for its object, so that all variants share one MjData layout."""

    geoms: int      # geoms of the object body: the most parts of any object
    meshes: int     # mesh assets for the object's mesh parts: the most mesh parts of any object
    faces: int      # triangles over those assets and the pad mesh (0 without mesh assets)


def object_slots(scene: SceneSpec) -> ObjectSlots:
    """The slots every variant of `scene` reserves (reads the convex hull of every mesh in the scene once)."""
    geoms, meshes, need = 1, 0, []
    for o in scene.objects:
        parts = object_parts(o)
        mesh_parts = [p for p in parts if p.shape == "mesh"]
        geoms, meshes = max(geoms, len(parts)), max(meshes, len(mesh_parts))
        need.append((sum(_mesh_faces(p) for p in mesh_parts), len(mesh_parts)))
    if meshes == 0:
        return ObjectSlots(geoms, 0, 0)
    # The pad takes what is left, at least a tetrahedron. Closed triangle meshes have an even number of
    # faces, so the pad's count is even too and a pyramid over a polygon (2 n - 2 faces) matches it.
    faces = max(f + FILLER_FACES * (meshes - m) for f, m in need) + FILLER_FACES
    return ObjectSlots(geoms, meshes, faces)


def pyramid_mesh(faces: int, radius: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """A closed pyramid over a regular polygon with exactly `faces` triangles (even, >= 4), outward wound."""
    if faces < 4 or faces % 2:
        raise ValueError(f"pyramid_mesh: faces must be even and >= 4, got {faces}")
    n = (faces + 2) // 2
    a = 2.0 * np.pi * np.arange(n) / n
    v = np.vstack([np.column_stack([radius * np.cos(a), radius * np.sin(a), np.zeros(n)]), [[0.0, 0.0, radius]]])
    side = [[i, (i + 1) % n, n] for i in range(n)]
    base = [[0, i + 1, i] for i in range(1, n - 1)]
    return v, np.array(side + base, dtype=np.int64)


def actuator_name(joint: str) -> str:
    return f"bgr_act_{joint}"


def pd_actuator_params(kp: np.ndarray, kd: np.ndarray):
    """Actuator gain, bias terms and command map of the PD servo tau = kp (q_cmd - q) + kd (qd_cmd - qd).

    Returns (gain, bias_q, bias_qd, ctrl_q, ctrl_qd): the actuator force is gain ctrl + bias_q q +
    bias_qd qd with ctrl = ctrl_q q_cmd + ctrl_qd qd_cmd. kp > 0: gain kp, ctrl = q_cmd + kd/kp qd_cmd;
    kp = 0 < kd: gain kd, ctrl = qd_cmd; kp = kd = 0: no force.
    """
    kp, kd = np.asarray(kp, dtype=float), np.asarray(kd, dtype=float)
    pos = kp > 0
    vel = ~pos & (kd > 0)
    gain = np.where(pos, kp, np.where(vel, kd, 0.0))
    ctrl_q = np.where(pos, 1.0, 0.0)
    ctrl_qd = np.where(pos, kd / np.where(pos, kp, 1.0), np.where(vel, 1.0, 0.0))
    return gain, -kp, -kd, ctrl_q, ctrl_qd


def _quat_pitch(pitch: float) -> np.ndarray:
    """wxyz quaternion of a rotation by `pitch` about world y."""
    return np.array([np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0])


def _robot_spec(scene: SceneSpec) -> mujoco.MjSpec:
    """The robot's composed URDF as an MjSpec, with the spec's joint parameters applied."""
    from bgr.robot.urdf import composed_urdf  # the robot description layer (simulator-free)

    robot = scene.robot
    urdf = composed_urdf(robot)
    path = Path(urdf) if isinstance(urdf, (str, Path)) and Path(str(urdf)).suffix == ".urdf" else None
    if path is not None:
        if not path.is_file():
            raise FileNotFoundError(f"robot {robot.name!r}: composed URDF {path} not found")
        spec = mujoco.MjSpec.from_file(str(path))
        spec.meshdir = str(path.parent)
        spec.compiler.meshdir = str(path.parent)
    else:
        spec = mujoco.MjSpec.from_string(str(urdf))
        spec.compiler.meshdir = str(Path(robot.source).parent)
    spec.compiler.fusestatic = False      # keep every URDF link a body: contact links, palm frame
    spec.compiler.discardvisual = False
    spec.discard_visual()                 # visual geoms and their meshes, before the scene adds its own
    names = {j.name for j in spec.joints}
    for group in (robot.arm, robot.hand.group):
        for k, jname in enumerate(group.joints):
            if jname not in names:
                raise ValueError(f"robot {robot.name!r}: joint {jname!r} of the spec is not in the composed URDF")
            j = spec.joint(jname)
            if j.type not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                raise ValueError(f"robot {robot.name!r}: joint {jname!r} must be revolute or prismatic")
            j.armature = float(group.armature[k])
            j.damping = [float(group.damping[k]), 0.0, 0.0]     # linear term; no damping polynomial
            j.frictionloss = 0.0
            j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            j.range = [float(group.lower[k]), float(group.upper[k])]
            j.actgravcomp = True
            j.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
            j.actfrcrange = [-float(group.effort[k]), float(group.effort[k])]
    for b in spec.bodies:
        if b.name != "world":
            b.gravcomp = 1.0
    for a, b in robot.collision_exclude:
        spec.add_exclude(bodyname1=a, bodyname2=b)
    return spec


def build_spec(scene: SceneSpec, object_index: int, scale: float = 1.0,
               slots: ObjectSlots | None = None, robot_spec: mujoco.MjSpec | None = None) -> mujoco.MjSpec:
    """The MjSpec of one world holding `scene.objects[object_index]` scaled by `scale`.

    `slots`: the scene's `object_slots`; `robot_spec`: a fresh copy of the robot's spec to build on
    (it is modified). Both are made here when not given; `VariantCompiler` passes them for speed.
    """
    if not 0 <= object_index < len(scene.objects):
        raise IndexError(f"object_index {object_index}: scene has {len(scene.objects)} objects")
    if not scale > 0:
        raise ValueError(f"scale: expected > 0, got {scale}")
    spec, q = _scene_head(scene, robot_spec)
    obj = scene.objects[object_index].scaled(scale)
    _add_object(spec, obj, slots if slots is not None else object_slots(scene), q, scene.table)
    _scene_tail(spec, scene)
    return spec


def build_union_spec(scene: SceneSpec, variants, robot_spec: mujoco.MjSpec | None = None) -> mujoco.MjSpec:
    """One MjSpec whose object body holds the geoms of every (object index, scale) in `variants`, in order.

    For engines that batch worlds on one model (MuJoCo Warp): a world shows one variant by keeping
    that variant's geoms in place and moving the others far away; the body's mass properties are the
    first variant's (an engine sets them per world). Everything else is `build_spec`'s scene.
    """
    if not variants:
        raise ValueError("build_union_spec: expected at least one (object index, scale) variant")
    objs = []
    for k, s in variants:
        if not 0 <= k < len(scene.objects):
            raise IndexError(f"object_index {k}: scene has {len(scene.objects)} objects")
        if not s > 0:
            raise ValueError(f"scale: expected > 0, got {s}")
        objs.append(scene.objects[k].scaled(s))
    spec, q = _scene_head(scene, robot_spec)
    body = _add_object_body(spec, objs[0], q, scene.table)
    for v, obj in enumerate(objs):
        parts = object_parts(obj)
        for slot, part in enumerate(parts):
            geom = body.add_geom(name=union_geom_name(v, slot), **_part_geom_kwargs(part, obj))
            if part.shape == "mesh":
                v_, f = convex_hull(part.mesh_file, part.size[0])
                spec.add_mesh(name=union_mesh_name(v, slot), uservert=v_.ravel().tolist(), userface=f.ravel().tolist())
                geom.meshname = union_mesh_name(v, slot)
            else:
                geom.size = list(part.size) + [0.0] * (3 - len(part.size))
    _scene_tail(spec, scene)
    return spec


def union_geom_name(variant: int, slot: int) -> str:
    """Name of part `slot` of variant `variant` in a union model (variant 0's first part keeps OBJECT_GEOM)."""
    return OBJECT_GEOM if variant == slot == 0 else f"{OBJECT_GEOM}_v{variant}_{slot}"


def union_mesh_name(variant: int, slot: int) -> str:
    return f"bgr_objmesh_v{variant}_{slot}"


def object_rest_pose(table, obj: ObjectSpec) -> np.ndarray:
    """(7,) pose of `obj` (already scaled) resting upright on the table's top centre: its body's qpos0."""
    normal = np.array([np.sin(table.pitch), 0.0, np.cos(table.pitch)])        # R_y(pitch) @ z, as in _scene_head
    return np.concatenate([np.asarray(table.top_center, dtype=float) + rest_height(obj) * normal,
                           _quat_pitch(table.pitch)])


def _scene_head(scene: SceneSpec, robot_spec: mujoco.MjSpec | None):
    """The spec up to the object: robot at its mount, options, table. Returns (spec, the table's quaternion)."""
    phys = scene.physics
    robot = scene.robot
    # The scene is built on top of the robot's own spec (no attach: names stay the URDF's).
    if robot is None:
        spec = mujoco.MjSpec()
    else:
        spec = robot_spec if robot_spec is not None else _robot_spec(scene)
    if robot is not None:
        mount = spec.worldbody.add_frame(name=MOUNT_FRAME, pos=list(robot.mount_pos), quat=list(robot.mount_quat))
        for b in list(spec.worldbody.bodies):
            b.set_frame(mount)   # fixed base: the root links keep no joint, now placed at the mount pose
    spec.modelname = "bgr_scene"
    spec.compiler.fusestatic = False
    spec.compiler.discardvisual = False   # the robot's visuals go in _robot_spec; the mesh store must stay
    spec.compiler.autolimits = True
    opt = spec.option
    opt.timestep = phys.dt
    opt.gravity = list(phys.gravity)
    opt.iterations = int(phys.solver_iterations)
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    cones = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC, "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}
    if phys.mujoco_cone not in cones:
        raise ValueError(f"PhysicsSpec.mujoco_cone: expected one of {sorted(cones)}, got {phys.mujoco_cone!r}")
    opt.cone = cones[phys.mujoco_cone]
    opt.impratio = float(phys.mujoco_impratio)
    if phys.restitution != 0.0:
        raise ValueError(
            f"PhysicsSpec.restitution: the MuJoCo backend models inelastic contacts only (0), got {phys.restitution}")

    # Table: a static box whose top face passes through top_center, pitched about y.
    t = scene.table
    q = _quat_pitch(t.pitch)
    normal = np.array([np.sin(t.pitch), 0.0, np.cos(t.pitch)])        # R_y(pitch) @ z
    center = np.asarray(t.top_center, dtype=float) - t.half_extents[2] * normal
    spec.worldbody.add_geom(
        name=TABLE_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(t.half_extents), pos=center.tolist(),
        quat=q.tolist(), friction=[t.friction, 0.005, 0.0001], rgba=[0.55, 0.45, 0.35, 1.0],
    )
    return spec, q


def _scene_tail(spec: mujoco.MjSpec, scene: SceneSpec) -> None:
    """The spec after the object: obstacles, the socket's exclude, actuators, contact sensors, contact softness."""
    phys = scene.physics
    robot = scene.robot
    _add_obstacles(spec, scene)
    if scene.socket is not None:      # the socket, not the table, carries the bulb: only its torque resists turning
        spec.add_exclude(bodyname1="world", bodyname2=OBJECT_BODY)

    if robot is not None:
        gain, bq, bqd, _, _ = pd_actuator_params(robot.stacked("kp"), robot.stacked("kd"))
        for k, jname in enumerate(robot.joint_names):
            spec.add_actuator(
                name=actuator_name(jname), target=jname, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                gaintype=mujoco.mjtGain.mjGAIN_FIXED, biastype=mujoco.mjtBias.mjBIAS_AFFINE,
                gainprm=[gain[k]] + [0.0] * 9, biasprm=[0.0, bq[k], bqd[k]] + [0.0] * 7,
                ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE, forcelimited=mujoco.mjtLimited.mjLIMITED_FALSE,
            )
        bodies = {b.name for b in spec.bodies}
        for link in robot.hand.contact_links:
            if link not in bodies:
                raise ValueError(f"robot {robot.name!r}: hand contact link {link!r} is not a body of the model")
            spec.add_sensor(
                name=contact_sensor_name(link), type=mujoco.mjtSensor.mjSENS_CONTACT,
                objtype=mujoco.mjtObj.mjOBJ_BODY, objname=link, reftype=mujoco.mjtObj.mjOBJ_BODY, refname=OBJECT_BODY,
                intprm=[1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND), 0, 1],   # data=found, no reduce, 1 slot
            )
    _set_contact_softness(spec, phys)


def _add_obstacles(spec: mujoco.MjSpec, scene: SceneSpec) -> None:
    """One mocap body per obstacle (a box) and, with a robot, a sensor counting its contacts with the robot."""
    for k, o in enumerate(scene.obstacles):
        body = spec.worldbody.add_body(name=obstacle_body_name(k), mocap=True, pos=list(o.center), quat=list(o.quat))
        body.add_geom(name=f"{obstacle_body_name(k)}_geom", type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=list(o.half_extents), rgba=[0.35, 0.45, 0.75, 1.0], friction=[0.5, 0.005, 0.0001])
        if scene.robot is not None:
            spec.add_sensor(
                name=obstacle_sensor_name(k), type=mujoco.mjtSensor.mjSENS_CONTACT,
                objtype=mujoco.mjtObj.mjOBJ_BODY, objname=obstacle_body_name(k),
                reftype=mujoco.mjtObj.mjOBJ_XBODY, refname=scene.robot.base_link,    # the robot's subtree
                intprm=[1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND), 0, 1])


# Impedance of the socket's frictionloss constraints. MuJoCo's frictionloss is soft: under a load far below
# the limit it still gives way at a rate set by the impedance, and with the default (0.9, 0.95) the
# bulb, which only the socket carries, sank under its own weight at 1 cm/s (2 cm in 2 s; 5 cm over a
# lightbulb episode, out of the hand's reach). At 0.9999 it moves 0.02 mm in 2 s.
SOCKET_IMPEDANCE = (0.9999, 0.9999)


def socket_frictionloss(scene: SceneSpec) -> np.ndarray | None:
    """Frictionloss (6,) of the object's free-joint dofs that make the socket, None without one."""
    s = scene.socket
    if s is None:
        return None
    return np.array([s.hold_force] * 3 + [s.hold_torque, s.hold_torque, s.torque])


def _add_object(spec: mujoco.MjSpec, obj: ObjectSpec, slots: ObjectSlots, q: np.ndarray,
                table) -> None:
    """The object body (free joint, explicit mass properties, one geom per part, padded to the slots) and its meshes."""
    parts = object_parts(obj)
    mesh_parts = [k for k, p in enumerate(parts) if p.shape == "mesh"]
    if len(parts) > slots.geoms or len(mesh_parts) > slots.meshes:
        raise ValueError(f"object {obj.name!r}: {len(parts)} parts / {len(mesh_parts)} mesh parts exceed the scene's "
                         f"slots ({slots.geoms} / {slots.meshes})")
    mesh_of_part = {}
    used = 0
    for slot, k in enumerate(mesh_parts):
        v, f = convex_hull(parts[k].mesh_file, parts[k].size[0])
        spec.add_mesh(name=mesh_asset_name(slot), uservert=v.ravel().tolist(), userface=f.ravel().tolist())
        mesh_of_part[k] = slot
        used += len(f)
    if slots.meshes:
        for slot in range(len(mesh_parts), slots.meshes):
            v, f = pyramid_mesh(FILLER_FACES)
            spec.add_mesh(name=mesh_asset_name(slot), uservert=v.ravel().tolist(), userface=f.ravel().tolist())
            used += FILLER_FACES
        v, f = pyramid_mesh(slots.faces - used)
        spec.add_mesh(name=mesh_asset_name(slots.meshes), uservert=v.ravel().tolist(), userface=f.ravel().tolist())
        # Every mesh asset is referenced by a non-colliding geom of a static store far below the table,
        # otherwise the compiler drops the unused ones and variants differ in layout.
        store = spec.worldbody.add_body(name=MESH_STORE, pos=[0.0, 0.0, -50.0])
        for slot in range(slots.meshes + 1):
            store.add_geom(name=f"{MESH_STORE}_{slot}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh_asset_name(slot),
                           contype=0, conaffinity=0, group=5, mass=0.0, rgba=[0.0, 0.0, 0.0, 0.0])

    body = _add_object_body(spec, obj, q, table)
    for slot in range(slots.geoms):
        if slot < len(parts):
            part = parts[slot]
            geom = body.add_geom(name=object_geom_name(slot), **_part_geom_kwargs(part, obj))
            if part.shape == "mesh":
                geom.meshname = mesh_asset_name(mesh_of_part[slot])
            else:
                geom.size = list(part.size) + [0.0] * (3 - len(part.size))
        else:
            # An unused slot: a tiny invisible sphere at the origin that never collides. MuJoCo leaves
            # geoms with contype = conaffinity = 0 out of the body's BVH (a layout size), so it keeps a
            # contype bit that no geom's conaffinity has: it is in the BVH, and no pair ever passes the filter.
            body.add_geom(name=object_geom_name(slot), type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[1e-4, 0.0, 0.0],
                          mass=0.0, contype=UNUSED_SLOT_CONTYPE, conaffinity=0, group=5, rgba=[0.0, 0.0, 0.0, 0.0],
                          friction=[obj.friction, 0.005, 0.0001], priority=1)


def _add_object_body(spec: mujoco.MjSpec, obj: ObjectSpec, q: np.ndarray, table):
    """The object body at its default pose (qpos0: resting upright on the table's top centre), free joint,
    explicit mass properties, no geoms yet."""
    rest = object_rest_pose(table, obj)[:3]
    body = spec.worldbody.add_body(name=OBJECT_BODY, pos=rest.tolist(), quat=q.tolist())
    body.add_freejoint(name=OBJECT_JOINT)
    # A massless child makes the object body non-"simple" for every shape: MuJoCo treats a free body
    # whose inertial frame is its own frame (primitives, not meshes) as simple, which changes MjData's
    # layout; with the child every variant has the layout of every other.
    body.add_body(name=OBJECT_ANCHOR)
    inertia = object_inertia(obj)
    body.explicitinertial = True
    body.mass = float(obj.mass)
    body.ipos = np.asarray(inertia.com, dtype=float).tolist()
    body.iquat = np.asarray(inertia.quat, dtype=float).tolist()
    body.inertia = np.asarray(inertia.moments, dtype=float).tolist()
    return body


def _part_geom_kwargs(part: ObjectPart, obj: ObjectSpec) -> dict:
    """The MjsGeom fields of one object part (shape, placement, contact priority, the object's friction)."""
    pq = np.asarray(part.quat, dtype=float)
    return dict(type=_GEOM_TYPES[part.shape], mass=0.0, priority=1, condim=3,
                friction=[obj.friction, 0.005, 0.0001], rgba=list(obj.rgba), pos=list(part.pos),
                quat=(pq / np.linalg.norm(pq)).tolist())


def _set_contact_softness(spec: mujoco.MjSpec, phys) -> None:
    """Give every geom PhysicsSpec's contact solref/solimp (so every contact pair uses them)."""
    solref = tuple(float(x) for x in phys.mujoco_contact_solref)
    solimp = tuple(float(x) for x in phys.mujoco_contact_solimp)
    if len(solref) != 2 or not solref[0] > 0 or not solref[1] > 0:
        raise ValueError(f"PhysicsSpec.mujoco_contact_solref: expected (timeconst > 0, dampratio > 0), got {solref}")
    if solref[0] < 2 * phys.dt - 1e-12:
        # MuJoCo would silently raise it to 2 dt (refsafe); refuse instead of ignoring the input.
        raise ValueError(f"PhysicsSpec.mujoco_contact_solref: timeconst {solref[0]} s is below 2 dt = "
                         f"{2 * phys.dt} s, which MuJoCo clamps to 2 dt")
    if (len(solimp) != 5 or not 0 < solimp[0] <= solimp[1] < 1 or not solimp[2] > 0
            or not 0 < solimp[3] < 1 or not solimp[4] >= 1):
        raise ValueError("PhysicsSpec.mujoco_contact_solimp: expected (dmin, dmax, width, midpoint, power) with "
                         f"0 < dmin <= dmax < 1, width > 0, 0 < midpoint < 1, power >= 1, got {solimp}")
    for g in spec.geoms:
        g.solref = list(solref)
        g.solimp = list(solimp)


def compile_world(scene: SceneSpec, object_index: int, scale: float = 1.0,
                  slots: ObjectSlots | None = None) -> mujoco.MjModel:
    """Compile one world's model, with the robot spec's PD gains (ctrl = q_cmd + kd/kp qd_cmd, see pd_actuator_params)."""
    return _checked(build_spec(scene, object_index, scale, slots).compile(), scene)


def _checked(model: mujoco.MjModel, scene: SceneSpec) -> mujoco.MjModel:
    """The model, after checking that no geom could collide with an unused object slot, with the socket's friction."""
    if np.any(model.geom_conaffinity & UNUSED_SLOT_CONTYPE):
        bad = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or str(g)
               for g in np.flatnonzero(model.geom_conaffinity & UNUSED_SLOT_CONTYPE)]
        raise ValueError(f"geoms {bad[:5]} have conaffinity bit 30, which bgr reserves for unused object slots")
    loss = socket_frictionloss(scene)
    if loss is not None:
        dof = int(model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, OBJECT_JOINT)])
        model.dof_frictionloss[dof:dof + 6] = loss
        model.dof_solimp[dof:dof + 6, :2] = SOCKET_IMPEDANCE
    return model


class VariantCompiler:
    """Compiles the variants of one scene; the robot's MjSpec (URDF parsed once) and the slots are shared."""

    def __init__(self, scene: SceneSpec):
        self.scene = scene
        self.slots = object_slots(scene)
        self._robot = _robot_spec(scene) if scene.robot is not None else None

    def spec(self, object_index: int, scale: float = 1.0) -> mujoco.MjSpec:
        robot = self._robot.copy() if self._robot is not None else None
        return build_spec(self.scene, object_index, scale, self.slots, robot)

    def compile(self, object_index: int, scale: float = 1.0) -> mujoco.MjModel:
        return _checked(self.spec(object_index, scale).compile(), self.scene)

    def compile_union(self, variants) -> mujoco.MjModel:
        """One model holding every (object index, scale) of `variants` in its object body (`build_union_spec`)."""
        robot = self._robot.copy() if self._robot is not None else None
        return _checked(build_union_spec(self.scene, list(variants), robot).compile(), self.scene)


# Model sizes that fix MjData's layout (what Batch.set_models compares); checked per variant for a clear error.
LAYOUT_SIZES = ("nq", "nv", "nu", "na", "nbody", "njnt", "ngeom", "nsite", "ncam", "nlight", "nbvh", "nbvhstatic",
                "nbvhdynamic", "nmocap", "nsensordata", "nflex", "neq", "ntendon", "nuserdata", "nplugin")


def layout_signature(model: mujoco.MjModel) -> dict[str, int]:
    """The model sizes that must agree between variants of one batch."""
    return {k: int(getattr(model, k)) for k in LAYOUT_SIZES if hasattr(model, k)}


@dataclass(frozen=True)
class SceneLayout:
    """Name-mapped addresses into qpos / qvel / ctrl / sensordata, identical for every variant."""

    joint_qpos: np.ndarray      # (nq,) qpos address of each spec joint, RobotSpec.joint_names order
    joint_dof: np.ndarray       # (nq,) dof address
    joint_ids: np.ndarray       # (nq,) joint ids
    actuators: np.ndarray       # (nq,) actuator id of each joint
    object_body: int
    object_geom: int            # the object's first geom (slot 0)
    object_geoms: np.ndarray    # every geom slot of the object body (parts and disabled padding)
    object_qpos: int            # 7 values: pos, quat wxyz
    object_dof: int             # 6 values: linear (world), angular (body frame)
    contact_sensor_adr: np.ndarray   # (L,) sensordata address of each contact link's "found" count
    contact_bodies: np.ndarray  # (L,) body id of each contact link
    robot_bodies: np.ndarray    # body ids of the robot
    obstacle_mocap: np.ndarray = field(default_factory=lambda: np.zeros(0, int))   # (K,) mocap id of each obstacle
    obstacle_sensor_adr: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # (K,) sensordata address


def scene_layout(model: mujoco.MjModel, scene: SceneSpec) -> SceneLayout:
    """Addresses of everything the backend reads or writes, looked up by name."""
    robot = scene.robot
    jnames = robot.joint_names if robot else ()
    jid = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in jnames], dtype=int)
    if np.any(jid < 0):
        raise ValueError(f"model lacks joints {[n for n, i in zip(jnames, jid) if i < 0]}")
    act = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, actuator_name(n)) for n in jnames], dtype=int)
    links = robot.hand.contact_links if robot else ()
    sid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, contact_sensor_name(n)) for n in links]
    cbodies = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in links], dtype=int)
    for name, b in zip(links, cbodies):
        colliding = (model.geom_bodyid == b) & ((model.geom_contype != 0) | (model.geom_conaffinity != 0))
        if not colliding.any():
            raise ValueError(f"robot {robot.name!r}: hand contact link {name!r} has no collision geometry, "
                             "so it can never touch the object")
    obj_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
    obj_jnt = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, OBJECT_JOINT)
    obstacles = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, obstacle_body_name(k))
                 for k in range(len(scene.obstacles))]
    ours = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in (OBJECT_BODY, OBJECT_ANCHOR, MESH_STORE)}
    ours |= set(obstacles)
    robot_bodies = np.array([b for b in range(1, model.nbody) if b not in ours], dtype=int) if robot else np.zeros(0, int)
    return SceneLayout(
        joint_qpos=model.jnt_qposadr[jid].astype(int) if len(jid) else np.zeros(0, int),
        joint_dof=model.jnt_dofadr[jid].astype(int) if len(jid) else np.zeros(0, int),
        joint_ids=jid,
        actuators=act,
        object_body=obj_body,
        object_geom=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, OBJECT_GEOM),
        object_geoms=np.flatnonzero(model.geom_bodyid == obj_body).astype(int),
        object_qpos=int(model.jnt_qposadr[obj_jnt]),
        object_dof=int(model.jnt_dofadr[obj_jnt]),
        contact_sensor_adr=np.array([model.sensor_adr[i] for i in sid], dtype=int),
        contact_bodies=cbodies,
        robot_bodies=robot_bodies,
        obstacle_mocap=np.array([model.body_mocapid[b] for b in obstacles], dtype=int),
        obstacle_sensor_adr=np.array([model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR,
                                                                         obstacle_sensor_name(k))]
                                      for k in range(len(obstacles)) if robot], dtype=int),
    )
