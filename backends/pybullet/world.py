"""One world of a scene in its own PyBullet DIRECT client: build it, read it, write it, step it.

Everything about the robot is addressed by name (joint and link names from `getJointInfo`), never
by Bullet's index order. Joint arrays here are in `RobotSpec.joint_names` order, except in
`dof_dynamics` and `dof_joints`: Bullet's "DoF order" (movable joints by index), which inverse
dynamics and the mass matrix require and the servo loop (group.py) works in.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pybullet as p

from bgr.backends.base import Contacts, SelfContact
from bgr.backends.pybullet import params
from bgr.backends.pybullet.selfcollision import excluded_pairs
from bgr.backends.pybullet.shapes import (
    create_object_shape, inertial_frame, is_hull, table_pose, table_rest_pose, wxyz_to_xyzw, xyzw_to_wxyz,
)
from bgr.geometry import quat_apply, quat_conj, quat_mul
from bgr.objects.mesh import rest_height
from bgr.objects.spec import ObjectSpec
from bgr.scene import SceneSpec

_MOVABLE = (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC)


@dataclass(frozen=True)
class RobotLayout:
    """Name-mapped Bullet indices of one loaded robot (identical in every world of a scene)."""

    joints: np.ndarray        # (nq,) Bullet joint index of each spec joint, RobotSpec.joint_names order
    dof_order: np.ndarray     # (nq,) spec index of each Bullet DoF (movable joints in index order)
    links: dict[str, int]     # link name -> Bullet link index (-1 for the base link)
    contact_links: np.ndarray  # (L,) Bullet link index of each hand contact link
    contact_of_link: dict[int, int]   # Bullet link index -> index into HandSpec.contact_links
    lower: np.ndarray         # (nq,) joint limits read back from Bullet after the spec was applied
    upper: np.ndarray


def robot_layout(body: int, client: int, scene: SceneSpec) -> tuple[RobotLayout, dict[int, int], dict[int, bool]]:
    """Name maps of a loaded robot, plus its link tree (parent per link, fixed-joint flags)."""
    robot = scene.robot
    where = f"robot {robot.name!r} (PyBullet)"
    joint_by_name: dict[str, int] = {}
    links = {p.getBodyInfo(body, physicsClientId=client)[0].decode(): -1}
    parents, fixed, movable, limits = {}, {}, [], {}
    for j in range(p.getNumJoints(body, physicsClientId=client)):
        info = p.getJointInfo(body, j, physicsClientId=client)
        name, jtype, link, parent = info[1].decode(), info[2], info[12].decode(), info[16]
        joint_by_name[name] = j
        links[link] = j
        parents[j] = parent
        fixed[j] = jtype == p.JOINT_FIXED
        if jtype in _MOVABLE:
            movable.append(j)
        elif jtype != p.JOINT_FIXED:
            raise ValueError(f"{where}: joint {name!r} has Bullet type {jtype}; only revolute, prismatic, fixed")
        limits[j] = (info[8], info[9])
    names = robot.joint_names
    missing = [n for n in names if n not in joint_by_name]
    if missing:
        raise ValueError(f"{where}: spec joints {missing} are not in the composed URDF")
    idx = np.array([joint_by_name[n] for n in names], dtype=int)
    not_movable = [n for n, j in zip(names, idx) if j not in movable]
    if not_movable:
        raise ValueError(f"{where}: spec joints {not_movable} are fixed in the URDF; expected revolute or prismatic")
    undriven = sorted(set(movable) - set(idx.tolist()))
    if undriven:
        extra = [p.getJointInfo(body, j, physicsClientId=client)[1].decode() for j in undriven]
        raise ValueError(f"{where}: URDF joints {extra} are movable but not in the spec's arm or hand joints "
                         f"(nothing would drive them)")
    spec_of_joint = {int(j): k for k, j in enumerate(idx)}
    dof_order = np.array([spec_of_joint[j] for j in sorted(movable)], dtype=int)
    cl = []
    for link in robot.hand.contact_links:
        if link not in links:
            raise ValueError(f"{where}: hand contact link {link!r} is not a link of the composed URDF")
        cl.append(links[link])
    layout = RobotLayout(
        joints=idx, dof_order=dof_order, links=links, contact_links=np.array(cl, dtype=int),
        contact_of_link={l: k for k, l in enumerate(cl)},
        lower=np.array([limits[j][0] for j in idx]), upper=np.array([limits[j][1] for j in idx]),
    )
    return layout, parents, fixed


def fidelity_warnings(scene: SceneSpec) -> list[str]:
    """Build-time warnings for spec fields PyBullet cannot represent faithfully (empty when nothing is lost)."""
    out = []
    robot = scene.robot
    if robot is not None:
        arm = robot.stacked("armature")
        if np.any(arm != 0.0):
            names = [n for n, a in zip(robot.joint_names, arm) if a != 0.0]
            out.append(f"PyBullet backend: PyBullet has no joint armature; for {len(names)} joints of robot "
                       f"{robot.name!r} (e.g. {names[0]!r}: {arm[arm != 0][0]} kg m^2) it is emulated by the servo "
                       f"(the joints follow MuJoCo's armature-loaded implicit step), but in an impact only the links' "
                       f"own momentum is transferred; see docs/engines.md")
    if scene.physics.restitution > 0.0:
        out.append(f"PyBullet backend: PhysicsSpec.restitution = {scene.physics.restitution} is passed to Bullet, "
                   f"whose multibody restitution depends on impact timing (speculative contacts) and can be lost; "
                   f"see docs/engines.md")
    return out


class World:
    """Table, robot (optional) and one object in a private DIRECT client."""

    def __init__(self, scene: SceneSpec, robot_urdf: str | None, object_index: int = 0):
        self.scene = scene
        self.client = c = p.connect(p.DIRECT)
        if c < 0:
            raise RuntimeError("PyBullet: could not open a DIRECT client")
        phys = scene.physics
        p.setGravity(*phys.gravity, physicsClientId=c)
        p.setPhysicsEngineParameter(**params.engine_parameters(phys.dt, phys.solver_iterations), physicsClientId=c)
        self._restitution = params.bullet_restitution(phys.restitution)
        self._friction = params.bullet_frictions(1.0, scene.table.friction)
        self._shape_cache: dict[tuple[int, float], int] = {}
        self._build_table()
        self.robot = -1
        self.layout: RobotLayout | None = None
        if scene.robot is not None:
            if robot_urdf is None:
                raise ValueError("World: the scene has a robot but no composed URDF path was given")
            self._build_robot(robot_urdf)
        self.object = -1
        self.object_spec: ObjectSpec | None = None
        self.set_object(object_index, 1.0)
        if self.robot >= 0:    # start at home, at rest
            self.set_joints(scene.robot.home, np.zeros(scene.robot.nq))

    # ------------------------------------------------------------ building
    def _build_table(self) -> None:
        t, c = self.scene.table, self.client
        center, quat = table_pose(t)
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(t.half_extents), physicsClientId=c)
        self.table = p.createMultiBody(0.0, shape, basePosition=center.tolist(), baseOrientation=wxyz_to_xyzw(quat),
                                       physicsClientId=c)
        p.changeDynamics(self.table, -1, lateralFriction=self._friction.table, restitution=self._restitution,
                         rollingFriction=0.0, spinningFriction=0.0, physicsClientId=c)

    def _build_robot(self, urdf: str) -> None:
        robot, c = self.scene.robot, self.client
        # Self-collision on for every pair, parent/child included (Bullet skips those by default); the
        # pairs MuJoCo skips are then switched off one by one below.
        flags = p.URDF_USE_INERTIA_FROM_FILE | p.URDF_USE_SELF_COLLISION | p.URDF_USE_SELF_COLLISION_INCLUDE_PARENT
        mount = np.asarray(robot.mount_quat, dtype=float)
        if not np.isfinite(mount).all() or np.linalg.norm(mount) < 1e-9:
            raise ValueError(f"robot {robot.name!r}: mount_quat must be a finite, non-zero quaternion")
        mount = mount / np.linalg.norm(mount)
        body = p.loadURDF(urdf, basePosition=list(robot.mount_pos), baseOrientation=wxyz_to_xyzw(mount),
                          useFixedBase=True, flags=flags, physicsClientId=c)
        if body < 0:
            raise RuntimeError(f"robot {robot.name!r}: PyBullet could not load the composed URDF {urdf}")
        self.robot = body
        layout, parents, fixed = robot_layout(body, c, self.scene)
        # MuJoCo's self-collision rule (weld bodies and their parents) plus the spec's exclusions, pair by pair.
        with_geometry = [l for l in sorted(layout.links.values())
                         if p.getCollisionShapeData(body, l, physicsClientId=c)]
        pairs = set(excluded_pairs(parents, fixed, with_geometry))
        for a, b in robot.collision_exclude:        # the spec's own exclusions, as MuJoCo's <exclude>
            missing = [n for n in (a, b) if n not in layout.links]
            if missing:
                raise ValueError(f"robot {robot.name!r}: collision_exclude names links {missing} that are not in "
                                 f"the composed URDF")
            pairs.add(tuple(sorted((layout.links[a], layout.links[b]))))
        for a, b in sorted(pairs):
            p.setCollisionFilterPair(body, body, a, b, 0, physicsClientId=c)
        p.changeDynamics(body, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        for link in layout.links.values():
            p.changeDynamics(body, link, lateralFriction=self._friction.robot, restitution=self._restitution,
                             rollingFriction=0.0, spinningFriction=0.0,
                             activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING, physicsClientId=c)
        lower, upper = robot.stacked("lower"), robot.stacked("upper")
        # Passive damping is applied (implicitly) by the servo, not by Bullet's explicit jointDamping.
        for k, j in enumerate(layout.joints):
            kw = dict(jointDamping=0.0, maxJointVelocity=params.MAX_JOINT_VELOCITY_CLAMP)
            if np.isfinite(lower[k]) and np.isfinite(upper[k]):
                kw.update(jointLowerLimit=float(lower[k]), jointUpperLimit=float(upper[k]))
            p.changeDynamics(body, int(j), physicsClientId=c, **kw)
        # Default velocity motors off: the joints are driven only by the torques of Eq. 5.
        jl = layout.joints.tolist()
        p.setJointMotorControlArray(body, jl, p.VELOCITY_CONTROL, targetVelocities=[0.0] * len(jl),
                                    forces=[0.0] * len(jl), physicsClientId=c)
        back = [p.getJointInfo(body, j, physicsClientId=c) for j in jl]
        self.layout = replace(layout, lower=np.array([b[8] for b in back]), upper=np.array([b[9] for b in back]))
        self._joint_list = jl
        self.dof_joints = [int(layout.joints[k]) for k in layout.dof_order]   # Bullet joints in DoF order
        self._dof_perm = layout.dof_order           # spec index of each DoF
        tilted = not np.allclose(np.abs(mount[0]), 1.0, atol=1e-12, rtol=0.0)
        self._gravity_in_base = (quat_apply(quat_conj(mount), np.asarray(self.scene.physics.gravity, float)).tolist()
                                 if tilted else None)
        base_info = p.getDynamicsInfo(body, -1, physicsClientId=c)
        self._base_inertial = (np.asarray(base_info[3], float), xyzw_to_wxyz(base_info[4]))

    def set_object(self, object_index: int, scale: float) -> None:
        """Replace the object by `scene.objects[object_index]` scaled by `scale`, keeping its pose."""
        objects = self.scene.objects
        if not 0 <= int(object_index) < len(objects):
            raise IndexError(f"object_index {object_index}: the scene has {len(objects)} objects")
        if not scale > 0:
            raise ValueError(f"set_object: scale must be > 0, got {scale}")
        c = self.client
        spec = objects[int(object_index)]
        spec = spec if scale == 1.0 else spec.scaled(float(scale))
        # The new object takes the old one's pose; the first one rests upright on the table's centre.
        pose = self.object_state()[0] if self.object >= 0 else None
        if self.object >= 0:
            p.removeBody(self.object, physicsClientId=c)
        if pose is None or not np.all(np.isfinite(pose)):
            pose = table_rest_pose(self.scene.table, rest_height(spec))
        key = (int(object_index), float(scale))
        if key not in self._shape_cache:
            self._shape_cache[key] = create_object_shape(spec, c)
        moments, com, quat = inertial_frame(spec)
        self.object = p.createMultiBody(
            float(spec.mass), self._shape_cache[key], basePosition=pose[:3].tolist(),
            baseOrientation=wxyz_to_xyzw(pose[3:]), baseInertialFramePosition=com.tolist(),
            baseInertialFrameOrientation=wxyz_to_xyzw(quat), physicsClientId=c)
        if self.object < 0:
            raise RuntimeError(f"object {spec.name!r}: PyBullet could not create its body")
        self.object_spec = spec
        self.object_index, self.object_scale = int(object_index), float(scale)
        self._obj_moments = moments                    # at the spec mass
        self._obj_com, self._obj_quat = com, quat
        self._obj_offset = bool(np.any(com != 0.0) or np.any(quat[1:] != 0.0))
        kw = dict(collisionMargin=0.0) if is_hull(spec) else {}
        p.changeDynamics(self.object, -1, localInertiaDiagonal=moments.tolist(), linearDamping=0.0,
                         angularDamping=0.0, restitution=self._restitution, rollingFriction=0.0,
                         spinningFriction=0.0, activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING,
                         physicsClientId=c, **kw)
        self.set_object_friction(spec.friction)

    def set_object_friction(self, friction: float) -> None:
        f = params.bullet_frictions(float(friction), self.scene.table.friction)
        p.changeDynamics(self.object, -1, lateralFriction=f.object, physicsClientId=self.client)
        self.object_friction = float(friction)

    def set_object_mass(self, mass: float) -> None:
        """Set the mass; the inertia scales with it (the shape's density changes)."""
        if not mass > 0:
            raise ValueError(f"set_object_mass: mass must be > 0, got {mass}")
        moments = self._obj_moments * (float(mass) / self.object_spec.mass)
        p.changeDynamics(self.object, -1, mass=float(mass), localInertiaDiagonal=moments.tolist(),
                         physicsClientId=self.client)

    def object_mass(self) -> tuple[float, np.ndarray]:
        """Mass (kg) and principal moments (3,) read back from Bullet."""
        info = p.getDynamicsInfo(self.object, -1, physicsClientId=self.client)
        return float(info[0]), np.asarray(info[2], float)

    # ------------------------------------------------------------- robot state
    def joints(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and velocities (nq,), spec order."""
        states = p.getJointStates(self.robot, self._joint_list, physicsClientId=self.client)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def dof_dynamics(self, q_dof: list, qd_dof: list, zero: list):
        """Gravity torque, gravity + Coriolis torque (inverse dynamics at zero acceleration) and mass matrix rows at q, DoF order."""
        c, body = self.client, self.robot
        tilted = self._gravity_in_base is not None
        if tilted:       # Bullet's inverse dynamics of a fixed base uses the gravity vector as given, in the base frame
            p.setGravity(*self._gravity_in_base, physicsClientId=c)
        try:
            tau_g = p.calculateInverseDynamics(body, q_dof, zero, zero, physicsClientId=c)
            tau_gc = p.calculateInverseDynamics(body, q_dof, qd_dof, zero, physicsClientId=c)
        finally:
            if tilted:
                p.setGravity(*self.scene.physics.gravity, physicsClientId=c)
        return tau_g, tau_gc, p.calculateMassMatrix(body, q_dof, physicsClientId=c)

    def step(self) -> None:
        p.stepSimulation(physicsClientId=self.client)

    def set_joints(self, q: np.ndarray, qd: np.ndarray) -> None:
        p.resetJointStatesMultiDof(self.robot, self._joint_list, [[float(x)] for x in q],
                                   targetVelocities=[[float(x)] for x in qd], physicsClientId=self.client)

    def link_poses(self, links: list[int]) -> np.ndarray:
        """World poses (len(links), 7) of robot link frames (URDF link frames), by Bullet link index."""
        out = np.empty((len(links), 7))
        c = self.client
        kids = [l for l in links if l >= 0]
        states = p.getLinkStates(self.robot, kids, computeForwardKinematics=1, physicsClientId=c) if kids else []
        it = iter(states)
        for k, l in enumerate(links):
            if l >= 0:
                s = next(it)
                out[k, :3], out[k, 3:] = s[4], xyzw_to_wxyz(s[5])
            else:
                pos, orn = p.getBasePositionAndOrientation(self.robot, physicsClientId=c)
                q_com = xyzw_to_wxyz(orn)
                q_link = quat_mul(q_com, quat_conj(self._base_inertial[1]))
                out[k, :3] = np.asarray(pos) - quat_apply(q_link, self._base_inertial[0])
                out[k, 3:] = q_link
        return out

    # ------------------------------------------------------------ object state
    def object_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Object frame pose (7,) wxyz and the velocity (6,) of its frame origin, world frame."""
        c = self.client
        pos, orn = p.getBasePositionAndOrientation(self.object, physicsClientId=c)
        lin, ang = p.getBaseVelocity(self.object, physicsClientId=c)
        pos, q, v, w = np.asarray(pos, float), xyzw_to_wxyz(orn), np.asarray(lin, float), np.asarray(ang, float)
        if self._obj_offset:
            q = quat_mul(q, quat_conj(self._obj_quat))
            com_world = quat_apply(q, self._obj_com)
            pos = pos - com_world
            v = v - np.cross(w, com_world)
        return np.concatenate([pos, q]), np.concatenate([v, w])

    def set_object_state(self, pose: np.ndarray, vel: np.ndarray) -> None:
        """Place the object frame at `pose` (7,) with origin velocity `vel` (6,)."""
        pos, q = np.asarray(pose[:3], float), np.asarray(pose[3:], float) / np.linalg.norm(pose[3:])
        v, w = np.asarray(vel[:3], float), np.asarray(vel[3:], float)
        if self._obj_offset:
            com_world = quat_apply(q, self._obj_com)
            pos = pos + com_world
            v = v + np.cross(w, com_world)
            q = quat_mul(q, self._obj_quat)
        c = self.client
        p.resetBasePositionAndOrientation(self.object, pos.tolist(), wxyz_to_xyzw(q), physicsClientId=c)
        p.resetBaseVelocity(self.object, v.tolist(), w.tolist(), physicsClientId=c)

    def detect_contacts(self) -> None:
        """Refresh contact points without stepping (after a reset)."""
        p.performCollisionDetection(physicsClientId=self.client)

    # ------------------------------------------------------------ contacts
    def _touches(self):
        """Bullet contact points between hand contact links and the object that are touches."""
        if self.robot < 0:
            return []
        pts = p.getContactPoints(self.robot, self.object, physicsClientId=self.client)
        m = self.layout.contact_of_link
        return [cp for cp in pts if cp[3] in m and (cp[8] <= params.CONTACT_DISTANCE or cp[9] > 0.0)]

    def contact_flags(self, out: np.ndarray) -> None:
        out[:] = False
        m = self.layout.contact_of_link if self.layout else {}
        for cp in self._touches():
            out[m[cp[3]]] = True

    def contacts(self) -> Contacts:
        """Every hand-object touch: midpoint of the two witness points, normal from the hand into the object."""
        pts = self._touches()
        m = self.layout.contact_of_link if self.layout else {}
        if not pts:
            return Contacts(points=np.zeros((0, 3)), normals=np.zeros((0, 3)), forces=np.zeros(0),
                            link=np.zeros(0, dtype=int))
        a = np.array([cp[5] for cp in pts])
        b = np.array([cp[6] for cp in pts])
        n = -np.array([cp[7] for cp in pts])       # contactNormalOnB points from the object (B) to the hand (A)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        return Contacts(points=(a + b) / 2.0, normals=n, forces=np.array([max(cp[9], 0.0) for cp in pts]),
                        link=np.array([m[cp[3]] for cp in pts], dtype=int))

    def self_contacts(self) -> tuple[SelfContact, ...]:
        """Robot-robot contact points with negative distance, after a fresh collision pass (no step)."""
        if self.robot < 0:
            return ()
        p.performCollisionDetection(physicsClientId=self.client)
        name = {i: n for n, i in self.layout.links.items()}
        return tuple(SelfContact(name[cp[3]], name[cp[4]], float(cp[8]))
                     for cp in p.getContactPoints(self.robot, self.robot, physicsClientId=self.client)
                     if cp[8] < 0 and cp[3] < cp[4])

    def close(self) -> None:
        if self.client >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = -1
