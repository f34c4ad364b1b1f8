"""One bgr world as one SAPIEN scene on the PhysX CPU system (no render system): table, robot, object.

Joints follow tau = clip(Kp (q_cmd - q) + Kd (qd_cmd - qd) + tau_g, +-effort) with tau_g from
`compute_passive_force(gravity=True)`, recomputed before every physics step, in one of two modes:
- "drive" (default): the PD part as PhysX force-mode drives (integrated implicitly by the solver:
  stable for stiff gains on light finger links), tau_g and saturated torques as joint forces (servo.py);
- "torque": the law evaluated explicitly (bgr.control.pd.pd_torque) and applied with `set_qf`,
  like PyBullet; passive damping is then a zero-stiffness drive. Explicit PD diverges where
  kd dt / I > 2 (light links without armature), so it is for checks and comparisons.
"""

from __future__ import annotations

import math

import numpy as np
import sapien
from sapien import physx

from bgr.backends.base import Contacts, SelfContact
from bgr.backends.sapien.friction import pair_friction, physx_frictions
from bgr.backends.sapien.selfcollision import ignore_masks
from bgr.backends.sapien.servo import ServoGains, servo_step
from bgr.backends.sapien.shapes import object_shapes, set_mass_properties, table_pose
from bgr.control.pd import pd_torque
from bgr.objects.mesh import rest_height
from bgr.objects.spec import ObjectSpec
from bgr.scene import SceneSpec

PD_MODES = ("drive", "torque")
NO_LIMIT = 3.4e38           # PhysX "no force limit"
MAX_JOINT_SPEED = 1.0e4     # rad/s: PhysX clamps joint speed at 100 rad/s by default; bgr has no clamp
MAX_BODY_SPEED = 1.0e4      # rad/s: PhysX clamps body angular speed at 100 rad/s by default
FAULT_JOINT_SPEED = 1.0e3   # rad/s: a joint faster than this has diverged
# m/s or rad/s: an object faster than this has diverged. Free fall gains 9.8 m/s per second, and an
# object knocked off the table falls without end (there is no floor): 1e3 m/s takes 100 s to reach.
FAULT_OBJECT_SPEED = 1.0e3
ROBOT_COLLISION_ID = 1      # PhysX collision group word g3 shared by the robot's links (see selfcollision.py)
# PhysX creates (speculative) contacts within the contact offset: 1 cm by default, which makes
# neighbouring fingers cost solver rows all the time (a 27-DoF robot stepped ~2.5x slower).
# 2 mm exceeds the distance a finger (< 0.5 m/s) or a lifted object covers in one 4 ms step.
CONTACT_OFFSET = 2.0e-3     # m
# A PhysX contact point (speculative up to the contact offset) is a touch when it carries force or
# its separation is below this (resting contacts sit at ~1e-8 m).
TOUCH_DISTANCE = 1.0e-4     # m


def pose7(pose: sapien.Pose) -> np.ndarray:
    """A SAPIEN pose as (x, y, z, qw, qx, qy, qz)."""
    return np.concatenate([pose.p, pose.q]).astype(np.float64)


def sapien_pose(p7) -> sapien.Pose:
    """(x, y, z, qw, qx, qy, qz) as a SAPIEN pose (quaternion normalised)."""
    p7 = np.asarray(p7, dtype=np.float64)
    q = p7[3:7]
    n = np.linalg.norm(q)
    if not n > 0:
        raise ValueError(f"pose {p7.tolist()}: quaternion has zero norm")
    return sapien.Pose(p=p7[:3].astype(np.float32), q=(q / n).astype(np.float32))


def _rotate(q, v) -> np.ndarray:
    """Rotate vector v by the unit wxyz quaternion q."""
    w, x, y, z = (float(c) for c in q)
    u = np.array([x, y, z])
    t = 2.0 * np.cross(u, v)
    return np.asarray(v, dtype=np.float64) + w * t + np.cross(u, t)


def configure_physx(scene: SceneSpec) -> None:
    """Set SAPIEN's global PhysX defaults that every system, body and shape created next will take."""
    ph = scene.physics
    physx.set_scene_config(gravity=np.asarray(ph.gravity, dtype=np.float32), enable_pcm=True, enable_tgs=True,
                           cpu_workers=0)
    physx.set_body_config(solver_position_iterations=int(ph.solver_iterations), solver_velocity_iterations=1,
                          sleep_threshold=0.0)
    physx.set_shape_config(contact_offset=CONTACT_OFFSET, rest_offset=0.0)


class SapienWorld:
    """One world: a static table, an optional fixed-base robot loaded from a visual-free URDF, one object."""

    def __init__(self, scene: SceneSpec, object_spec: ObjectSpec, robot_urdf: str | None, pd_mode: str = "drive"):
        if pd_mode not in PD_MODES:
            raise ValueError(f"pd_mode: expected one of {PD_MODES}, got {pd_mode!r}")
        self.pd_mode = pd_mode
        if (scene.robot is None) != (robot_urdf is None):
            raise ValueError("SapienWorld: robot_urdf must be given exactly when scene.robot is set")
        self.spec = scene
        self.robot_urdf = robot_urdf
        ph = scene.physics
        if not ph.dt > 0:
            raise ValueError(f"PhysicsSpec.dt: expected a positive time step, got {ph.dt}")
        if int(ph.solver_iterations) < 1:
            raise ValueError(f"PhysicsSpec.solver_iterations: expected >= 1, got {ph.solver_iterations}")
        self.dt = float(ph.dt)
        self.iterations = int(ph.solver_iterations)
        self.restitution = float(ph.restitution)
        configure_physx(scene)
        self.scene = sapien.Scene([physx.PhysxCpuSystem()])
        self.scene.set_timestep(self.dt)
        self.system = self.scene.physx_system
        self.faulted = False
        self.fault_reason = ""
        # PhysX reports the contacts of the last step; after a reset they describe another state, and
        # after set_object they point at the removed object (reading them would crash). Until the next
        # step the world reports no contacts.
        self._contacts_valid = False
        self._build_table()
        self.art = None
        self.nq = 0
        self.joints, self.links, self.contact_index = [], {}, {}
        self.perm = np.zeros(0, dtype=np.int64)
        if scene.robot is not None:
            self._build_robot(robot_urdf)
        self.obj_entity = None
        self.set_object(object_spec)
        self.reset(scene.robot.home if scene.robot is not None else np.zeros(0), self.resting_pose(object_spec))

    def resting_pose(self, spec: ObjectSpec) -> np.ndarray:
        """The initial object pose: upright on the table top at its centre (the robot starts at home)."""
        t = self.spec.table
        up = np.array([np.sin(t.pitch), 0.0, np.cos(t.pitch)])
        p = np.asarray(t.top_center, dtype=np.float64) + rest_height(spec) * up
        return np.concatenate([p, [np.cos(t.pitch / 2), 0.0, np.sin(t.pitch / 2), 0.0]])

    # ---------------------------------------------------------------- build
    def _build_table(self) -> None:
        t = self.spec.table
        if any(h <= 0 for h in t.half_extents) or t.friction < 0:
            raise ValueError(f"TableSpec: half_extents must be > 0 and friction >= 0, got {t}")
        # Materials are per world: set_object_friction rewrites all three (see friction.py).
        self.table_material = physx.PhysxMaterial(float(t.friction), float(t.friction), self.restitution)
        self.robot_material = physx.PhysxMaterial(1.0, 1.0, self.restitution)
        body = physx.PhysxRigidStaticComponent()
        body.attach(physx.PhysxCollisionShapeBox(np.array(t.half_extents, dtype=np.float32), self.table_material))
        ent = sapien.Entity()
        ent.name = "table"
        ent.add_component(body)
        ent.set_pose(table_pose(t))
        self.scene.add_entity(ent)
        self.table = ent

    def _build_robot(self, urdf: str) -> None:
        robot = self.spec.robot
        loader = self.scene.create_urdf_loader()
        loader.fix_root_link = True
        builder = loader.load_file_as_articulation_builder(urdf)
        builder.set_initial_pose(sapien_pose(np.concatenate([robot.mount_pos, robot.mount_quat])))
        links = builder.link_builders
        index = {b.name: b.index for b in links}
        extra = tuple((index[a], index[b]) for a, b in robot.collision_exclude)
        masks = ignore_masks([None if b.parent is None else b.parent.index for b in links],
                             [b.parent is None or b.joint_record.joint_type == "fixed" for b in links],
                             extra_pairs=extra)
        for b, mask in zip(links, masks):
            b.collision_groups = [1, 1, mask, ROBOT_COLLISION_ID]
        art = builder.build(fix_root_link=True)
        art.set_solver_position_iterations(self.iterations)
        art.set_solver_velocity_iterations(1)
        art.set_sleep_threshold(0.0)
        for link in art.get_links():
            for shape in link.get_collision_shapes():
                shape.set_physical_material(self.robot_material)
            link.set_linear_damping(0.0)
            link.set_angular_damping(0.0)
            link.set_max_angular_velocity(MAX_BODY_SPEED)

        active = art.get_active_joints()
        index = {j.get_name(): i for i, j in enumerate(active)}
        names = robot.joint_names
        missing = [n for n in names if n not in index]
        if missing:
            raise ValueError(f"robot {robot.name!r} ({robot.source}): joints {missing} of the robot spec are not "
                             f"active joints of the URDF {urdf}; URDF has {sorted(index)}")
        extra = sorted(set(index) - set(names))
        if extra:
            raise ValueError(f"robot {robot.name!r} ({robot.source}): URDF {urdf} has movable joints {extra} that "
                             f"the robot spec does not list (every movable joint must be driven)")
        self.perm = np.array([index[n] for n in names], dtype=np.int64)   # bgr joint i -> SAPIEN dof perm[i]
        self.nq = len(names)
        armature, lower, upper = robot.stacked("armature"), robot.stacked("lower"), robot.stacked("upper")
        for i, name in enumerate(names):
            j = active[index[name]]
            j.set_limits(np.array([[lower[i], upper[i]]], dtype=np.float32))   # the spec's limits, as on MuJoCo
            j.set_armature(np.array([armature[i]], dtype=np.float32))
            j.set_friction(0.0)
            j.set_max_velocity(MAX_JOINT_SPEED)
        self.art = art
        self.active = active                               # SAPIEN dof order
        self.joints = [active[index[n]] for n in names]    # bgr order
        self.links = {link.get_name(): link for link in art.get_links()}
        missing = [n for n in robot.hand.contact_links if n not in self.links]
        if missing:
            raise ValueError(f"robot {robot.name!r}: hand contact_links {missing} are not links of the URDF {urdf}")
        self.contact_index = {self.links[n]: i for i, n in enumerate(robot.hand.contact_links)}
        self.effort = self._to_sapien(robot.stacked("effort"))
        self.damping = self._to_sapien(robot.stacked("damping"))
        self.set_gains(robot.stacked("kp"), robot.stacked("kd"))

    def _to_sapien(self, x: np.ndarray) -> np.ndarray:
        """A per-joint array from bgr order (last axis) to SAPIEN's active-joint order."""
        x = np.asarray(x, dtype=np.float64)
        out = np.empty_like(x)
        out[..., self.perm] = x
        return out

    # -------------------------------------------------------------- object
    def set_object(self, spec: ObjectSpec) -> None:
        """Replace the object by `spec` (at the old object's pose; callers reset it)."""
        pose = self.obj_entity.get_pose() if self.obj_entity is not None else sapien.Pose(p=[0.0, 0.0, 1.0])
        if self.obj_entity is not None:
            self.scene.remove_entity(self.obj_entity)
        self.obj_material = physx.PhysxMaterial(float(spec.friction), float(spec.friction), self.restitution)
        self.obj_friction = float(spec.friction)
        body = physx.PhysxRigidDynamicComponent()
        for shape in object_shapes(spec, self.obj_material):
            body.attach(shape)
        set_mass_properties(body, spec)
        com = np.asarray(body.get_cmass_local_pose().p, dtype=np.float64)
        self._com_local = com if np.any(com != 0.0) else None
        body.set_linear_damping(0.0)
        body.set_angular_damping(0.0)
        body.set_max_angular_velocity(MAX_BODY_SPEED)
        body.set_sleep_threshold(0.0)
        body.set_solver_position_iterations(self.iterations)
        body.set_solver_velocity_iterations(1)
        ent = sapien.Entity()
        ent.name = f"object:{spec.name}"
        ent.add_component(body)
        ent.set_pose(pose)
        self.scene.add_entity(ent)
        self.obj_entity, self.obj, self.obj_spec = ent, body, spec
        self._contacts_valid = False
        self._apply_friction()

    def set_object_mass(self, mass: float) -> None:
        """Object mass in kg; the inertia scales by the same factor (same shape, same density profile)."""
        if not mass > 0:
            raise ValueError(f"object mass: expected > 0 kg, got {mass}")
        factor = mass / self.obj.get_mass()
        inertia = self.obj.get_inertia() * factor
        self.obj.set_mass(float(mass))
        self.obj.set_inertia(inertia.astype(np.float32))

    def set_object_friction(self, friction: float) -> None:
        """The friction of every object contact (MuJoCo's contact-priority semantics, see friction.py)."""
        if not friction >= 0:
            raise ValueError(f"object friction: expected >= 0, got {friction}")
        self.obj_friction = float(friction)
        self._apply_friction()

    def _apply_friction(self) -> None:
        """Object, table and robot materials (static = dynamic) whose pair averages give MuJoCo's pair values."""
        fr = physx_frictions(self.obj_friction, float(self.spec.table.friction))
        pairs = ((self.obj_material, fr.object), (self.table_material, fr.table), (self.robot_material, fr.robot))
        for mat, mu in pairs:
            mat.set_static_friction(mu)
            mat.set_dynamic_friction(mu)

    def object_friction(self) -> float:
        """The object friction in bgr's convention: PhysX's object-table pair value of the materials it holds."""
        return float(pair_friction(self.obj_material.get_static_friction(), self.table_material.get_static_friction()))

    def object_mass(self) -> float:
        return float(self.obj.get_mass())

    def object_inertia(self) -> np.ndarray:
        """Principal moments of inertia (3,) about the centre of mass, kg m^2, as PhysX holds them."""
        return self.obj.get_inertia().astype(np.float64)

    def _com_offset(self, quat) -> np.ndarray:
        """World vector from the object frame origin to its centre of mass, for object orientation `quat`."""
        if self._com_local is None:
            return np.zeros(3)
        return _rotate(quat, self._com_local)

    def object_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Object frame pose (7,) and the velocity (6,) of the object frame origin, world frame."""
        pose = self.obj_entity.get_pose()
        p, q = pose.p, pose.q
        w = self.obj.get_angular_velocity().astype(np.float64)
        v = self.obj.get_linear_velocity().astype(np.float64)
        if self._com_local is not None:
            v = v - np.cross(w, self._com_offset(q))    # v_origin = v_com + w x (origin - com)
        return (np.array([p[0], p[1], p[2], q[0], q[1], q[2], q[3]], dtype=np.float64),
                np.array([v[0], v[1], v[2], w[0], w[1], w[2]]))

    def set_object_velocity(self, vel: np.ndarray) -> None:
        """Set the object frame origin's velocity (vx, vy, vz, wx, wy, wz), world frame."""
        vel = np.asarray(vel, dtype=np.float64)
        w = vel[3:6]
        v_com = vel[:3] + np.cross(w, self._com_offset(self.obj_entity.get_pose().q))
        self.obj.set_linear_velocity(v_com.astype(np.float32))
        self.obj.set_angular_velocity(w.astype(np.float32))

    def set_object_pose(self, pose) -> None:
        """Teleport the object to `pose` (7,) at rest; the robot and the fault flag are left as they are.

        The contacts of the last step described the old pose, so none are reported until the next step.
        """
        self.obj_entity.set_pose(sapien_pose(pose))
        self.set_object_velocity(np.zeros(6))
        self._contacts_valid = False

    # ---------------------------------------------------------------- state
    def reset(self, q, object_pose, qd=None, object_velocity=None) -> None:
        """Joint positions/velocities (bgr order) and object pose/velocity; clears the fault flag and joint torques."""
        if self.art is not None:
            q = np.asarray(q, dtype=np.float64)
            qd = np.zeros(self.nq) if qd is None else np.asarray(qd, dtype=np.float64)
            self.art.set_qpos(self._to_sapien(q).astype(np.float32))
            self.art.set_qvel(self._to_sapien(qd).astype(np.float32))
            self.art.set_qf(np.zeros(self.nq, dtype=np.float32))
            for j, x in zip(self.active, self._to_sapien(q).tolist()):   # the next step sets new targets
                j.set_drive_target(x)
            self._last_x = None
        self.obj_entity.set_pose(sapien_pose(object_pose))
        self.set_object_velocity(np.zeros(6) if object_velocity is None else object_velocity)
        self.faulted = False
        self.fault_reason = ""
        self._contacts_valid = False

    def gains(self) -> tuple[np.ndarray, np.ndarray]:
        """Current kp, kd in bgr joint order."""
        return self.kp[self.perm].copy(), self.kd[self.perm].copy()

    def set_gains(self, kp, kd) -> None:
        """SI gains (bgr order); writes the PhysX drives of the PD mode."""
        self.kp = self._to_sapien(kp)
        self.kd = self._to_sapien(kd)
        if self.pd_mode == "drive":
            self.servo = ServoGains(self.kp, self.kd, self.damping, self.effort)
            self._d_on, self._v_factor = self.servo.drive_damping, self.servo.velocity_factor
            self._saturated = None       # drive properties are (re)written at the next step
            self._last_x = self._last_v = None
        else:
            # Passive viscous damping as a zero-stiffness drive toward zero velocity (PhysX has no other).
            for i, j in enumerate(self.active):
                j.set_drive_properties(0.0, float(self.damping[i]), NO_LIMIT, "force")
                j.set_drive_velocity_target(0.0)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        if self.art is None:
            return np.zeros(0), np.zeros(0)
        return (self.art.get_qpos()[self.perm].astype(np.float64),
                self.art.get_qvel()[self.perm].astype(np.float64))

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper limits (nq,) of the engine's joints, read by name, bgr order."""
        lim = np.array([j.get_limits()[0] for j in self.joints], dtype=np.float64).reshape(self.nq, 2)
        return lim[:, 0].copy(), lim[:, 1].copy()

    def link_pose(self, name: str) -> np.ndarray:
        link = self.links.get(name)
        if link is None:
            raise ValueError(f"link_pose: no robot link named {name!r}; links: {sorted(self.links)}")
        return pose7(link.get_entity_pose())

    # ----------------------------------------------------------------- step
    def _object_diverged(self) -> bool:
        v = self.obj.get_linear_velocity()
        w = self.obj.get_angular_velocity()
        s = max(abs(v[0]), abs(v[1]), abs(v[2]), abs(w[0]), abs(w[1]), abs(w[2]))
        return not s < FAULT_OBJECT_SPEED          # also True for NaN

    def _joints_diverged(self, q: np.ndarray, qd: np.ndarray) -> bool:
        return not (math.isfinite(float(q.sum())) and float(np.abs(qd).max()) < FAULT_JOINT_SPEED)

    def step(self, q_cmd: np.ndarray, qd_cmd: np.ndarray) -> None:
        """T physics steps; before step k the joints get the Eq. 5 torque for q_cmd[k], qd_cmd[k] (bgr order)."""
        if self.faulted:
            return
        scene, art = self.scene, self.art
        if art is None:
            for _ in range(len(q_cmd)):
                scene.step()
                self._contacts_valid = True
                if self._object_diverged():
                    return self._fault(f"object speed above {FAULT_OBJECT_SPEED:g} m/s or rad/s, or not finite")
            return
        qc, qdc = self._to_sapien(q_cmd), self._to_sapien(qd_cmd)
        write = self._write_drives if self.pd_mode == "drive" else self._write_torques
        for k in range(len(qc)):
            q, qd = art.get_qpos(), art.get_qvel()
            if self._joints_diverged(q, qd):
                return self._fault(f"joint speed above {FAULT_JOINT_SPEED:g} rad/s, or joint state not finite")
            write(q, qd, qc[k], qdc[k], art.compute_passive_force(True, False))
            scene.step()
            self._contacts_valid = True
            if self._object_diverged():
                return self._fault(f"object speed above {FAULT_OBJECT_SPEED:g} m/s or rad/s, or not finite")
        if self._joints_diverged(art.get_qpos(), art.get_qvel()):
            self._fault(f"joint speed above {FAULT_JOINT_SPEED:g} rad/s, or joint state not finite")

    def _fault(self, reason: str) -> None:
        """Flag the world; it stops advancing until reset."""
        self.faulted = True
        self.fault_reason = reason

    def _write_torques(self, q, qd, q_cmd, qd_cmd, tau_g) -> None:
        """"torque" mode: the clipped Eq. 5 torque, explicit, as joint force."""
        self.art.set_qf(pd_torque(q, qd, q_cmd, qd_cmd, self.kp, self.kd, tau_g, self.effort).astype(np.float32))

    def _write_drives(self, q, qd, q_cmd, qd_cmd, tau_g) -> None:
        """"drive" mode: drive properties where saturation changed, drive targets, joint force (servo.py)."""
        s = servo_step(self.servo, q, qd, q_cmd, qd_cmd, tau_g, self._d_on, self._v_factor)
        joints = self.active
        if self._saturated is None:
            changed = range(self.nq)
        elif s.saturated.any() or self._saturated.any():
            changed = np.flatnonzero(s.saturated != self._saturated)
        else:
            changed = ()
        for i in changed:
            joints[i].set_drive_properties(float(s.stiffness[i]), float(s.damping[i]), NO_LIMIT, "force")
        self._saturated = s.saturated
        x, v = s.x_t.tolist(), s.v_t.tolist()
        if x != self._last_x:            # unchanged targets (a held command) need no writes
            for j, value in zip(joints, x):
                j.set_drive_target(value)
            self._last_x = x
        if v != self._last_v:
            for j, value in zip(joints, v):
                j.set_drive_velocity_target(value)
            self._last_v = v
        self.art.set_qf(s.force.astype(np.float32))

    # ------------------------------------------------------------- contacts
    def _hand_object_points(self):
        """Yield (link index, point, normal from hand into object, normal force, separation) per contact point."""
        if not self._contacts_valid:
            return
        obj, index, dt = self.obj, self.contact_index, self.dt
        for c in self.system.get_contacts():
            b0, b1 = c.bodies
            # PhysX contact normals point from the second body to the first.
            if b0 is obj:
                other, sign = b1, 1.0
            elif b1 is obj:
                other, sign = b0, -1.0
            else:
                continue
            link = index.get(other)
            if link is None:
                continue
            for p in c.points:
                n = np.asarray(p.normal, dtype=np.float64)
                yield link, p.position, sign * n, abs(float(np.dot(p.impulse, n))) / dt, p.separation

    def self_contacts(self) -> tuple[SelfContact, ...]:
        """Robot-robot contact points that penetrate. PhysX reports contacts from a step only: one step
        holding the current joints, then the state is put back."""
        if self.art is None:
            return ()
        q, qd = self.joint_state()
        pose, vel = self.object_state()
        self.step(np.repeat(q[None], 1, axis=0), np.zeros((1, self.nq)))
        names = {link: name for name, link in self.links.items()}
        out = []
        for c in self.system.get_contacts():
            b0, b1 = c.bodies
            if b0 in names and b1 in names:
                depth = min((float(p.separation) for p in c.points), default=0.0)
                if depth < 0:
                    out.append(SelfContact(names[b0], names[b1], depth))
        self.reset(q, pose, qd, vel)
        return tuple(out)

    def contact_flags(self) -> np.ndarray:
        flags = np.zeros(len(self.contact_index), dtype=bool)
        if self.art is None:
            return flags
        for link, _, _, force, sep in self._hand_object_points():
            if sep <= TOUCH_DISTANCE or force > 0.0:
                flags[link] = True
        return flags

    def contacts(self) -> Contacts:
        rows = [(lk, pt, n, f) for lk, pt, n, f, sep in (self._hand_object_points() if self.art is not None else ())
                if sep <= TOUCH_DISTANCE or f > 0.0]
        if not rows:
            return Contacts(points=np.zeros((0, 3)), normals=np.zeros((0, 3)), forces=np.zeros(0),
                            link=np.zeros(0, dtype=np.int64))
        link, pts, nrm, frc = zip(*rows)
        return Contacts(points=np.array(pts, dtype=np.float64), normals=np.array(nrm, dtype=np.float64),
                        forces=np.array(frc, dtype=np.float64), link=np.array(link, dtype=np.int64))
