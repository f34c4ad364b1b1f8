"""A block of worlds stepped together in one process: the Eq. 5 servo loop and the state snapshot.

The same class runs in the caller's process (one worker) or inside each worker process, writing
its state rows into arrays the backend reads without a round trip (shared memory in that case).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import chain

import numpy as np
import pybullet as p

from bgr.backends.base import Contacts
from bgr.backends.pybullet import params
from bgr.backends.pybullet.servo import servo_command
from bgr.backends.pybullet.world import World
from bgr.scene import SceneSpec


@dataclass
class StateArrays:
    """Everything the backend reads after a step, one row per world."""

    q: np.ndarray             # (W, nq)
    qd: np.ndarray            # (W, nq)
    object_pose: np.ndarray   # (W, 7)
    object_vel: np.ndarray    # (W, 6)
    flags: np.ndarray         # (W, L) bool
    faults: np.ndarray        # (W,) bool
    reason: np.ndarray        # (W,) int8: FAULT_REASONS index of the first fault since reset
    mass: np.ndarray          # (W,)
    inertia: np.ndarray       # (W, 3) principal moments
    friction: np.ndarray      # (W,)
    links: np.ndarray         # (W, S, 7): slot s holds Bullet link s - 1 (tracked links only)

    def rows(self, start: int, stop: int) -> "StateArrays":
        return StateArrays(**{k: v[start:stop] for k, v in self.__dict__.items()})


def state_layout(num_envs: int, nq: int, nflags: int, nslots: int) -> list[tuple[str, tuple, np.dtype]]:
    """Field name, shape and dtype of every StateArrays field (the order they are packed in)."""
    f8, b1 = np.dtype(np.float64), np.dtype(np.bool_)
    n = num_envs
    return [("q", (n, nq), f8), ("qd", (n, nq), f8), ("object_pose", (n, 7), f8), ("object_vel", (n, 6), f8),
            ("mass", (n,), f8), ("inertia", (n, 3), f8), ("friction", (n,), f8), ("links", (n, nslots, 7), f8),
            ("flags", (n, nflags), b1), ("faults", (n,), b1), ("reason", (n,), np.dtype(np.int8))]


def state_nbytes(layout) -> int:
    return sum(int(np.prod(shape)) * dt.itemsize for _, shape, dt in layout) + 8 * len(layout)


def state_arrays(buffer, layout) -> StateArrays:
    """Views of `buffer` (anything supporting the buffer protocol) as StateArrays."""
    out, offset = {}, 0
    for name, shape, dt in layout:
        count = int(np.prod(shape))
        out[name] = np.frombuffer(buffer, dtype=dt, count=count, offset=offset).reshape(shape)
        offset += count * dt.itemsize
        offset += (-offset) % 8
    return StateArrays(**out)


FAULT_REASONS = ("", "non-finite state", f"joint faster than {params.FAULT_JOINT_SPEED} rad/s",
                 f"object faster than {params.FAULT_OBJECT_SPEED} m/s or {params.FAULT_OBJECT_SPIN} rad/s",
                 "PyBullet error")
NONFINITE, JOINT_SPEED, OBJECT_SPEED, ENGINE_ERROR = 1, 2, 3, 4


def joint_fault(q: np.ndarray, qd: np.ndarray) -> int:
    """Fault reason of a joint state (0: valid)."""
    if not math.isfinite(float(q.sum()) + float(qd.sum())):
        return NONFINITE
    return JOINT_SPEED if qd.size and float(np.abs(qd).max()) >= params.FAULT_JOINT_SPEED else 0


def object_fault(pose: np.ndarray, vel: np.ndarray) -> int:
    """Fault reason of an object state (0: valid)."""
    if not math.isfinite(float(pose.sum()) + float(vel.sum())):
        return NONFINITE
    v, w = vel[:3], vel[3:]
    if float(v @ v) >= params.FAULT_OBJECT_SPEED ** 2 or float(w @ w) >= params.FAULT_OBJECT_SPIN ** 2:
        return OBJECT_SPEED
    return 0


class WorldGroup:
    """Worlds [start, start + W) of the backend, each in its own Bullet client."""

    def __init__(self, scene: SceneSpec, robot_urdf: str | None, object_indices, state: StateArrays):
        self.scene = scene
        self.robot_urdf = robot_urdf
        self.worlds = [World(scene, robot_urdf, int(i)) for i in object_indices]
        self.state = state
        robot = scene.robot
        n = len(self.worlds)
        self.nq = robot.nq if robot else 0
        self.kp = np.tile(robot.stacked("kp"), (n, 1)) if robot else np.zeros((n, 0))
        self.kd = np.tile(robot.stacked("kd"), (n, 1)) if robot else np.zeros((n, 0))
        self.effort = robot.stacked("effort") if robot else np.zeros(0)
        self.damping = robot.stacked("damping") if robot else np.zeros(0)
        self.armature = robot.stacked("armature") if robot else np.zeros(0)
        self.dof_perm = self.worlds[0].layout.dof_order if robot else np.zeros(0, dtype=int)
        self.tracked: list[int] = []
        if robot is not None:
            self.tracked.append(self.worlds[0].layout.links[robot.hand.palm.link])
        state.faults[:] = False
        state.reason[:] = 0
        for w in range(n):
            self._read_object_props(w)
        self.refresh(range(n))

    # ------------------------------------------------------------- snapshot
    def _read_object_props(self, w: int) -> None:
        mass, moments = self.worlds[w].object_mass()
        self.state.mass[w], self.state.inertia[w] = mass, moments
        self.state.friction[w] = self.worlds[w].object_friction

    def _fault(self, w: int, reason: int) -> None:
        if not self.state.faults[w]:
            self.state.reason[w] = reason
        self.state.faults[w] = True

    def refresh(self, ids) -> None:
        """Read worlds `ids` into the snapshot; a world whose state is invalid is flagged and left as it was."""
        s = self.state
        for w in ids:
            world = self.worlds[w]
            try:
                pose, vel = world.object_state()
                q, qd = world.joints() if self.nq else (None, None)
            except p.error:
                self._fault(w, ENGINE_ERROR)
                continue
            reason = object_fault(pose, vel) or (joint_fault(q, qd) if self.nq else 0)
            if reason:
                self._fault(w, reason)
                continue
            s.object_pose[w], s.object_vel[w] = pose, vel
            if self.nq:
                s.q[w], s.qd[w] = q, qd
                world.contact_flags(s.flags[w])
                if self.tracked:
                    s.links[w, [l + 1 for l in self.tracked]] = world.link_poses(self.tracked)

    def track(self, link: int) -> None:
        """Include Bullet link `link` in every snapshot from now on."""
        if link not in self.tracked:
            self.tracked.append(link)
            for w, world in enumerate(self.worlds):
                if not self.state.faults[w]:
                    self.state.links[w, link + 1] = world.link_poses([link])[0]

    # ------------------------------------------------------------- stepping
    def step(self, q_cmd: np.ndarray, qd_cmd: np.ndarray) -> None:
        """T physics steps; before step k every joint gets the servo command of q_cmd[:, k], qd_cmd[:, k] (servo.py).

        Eq. 5 with gravity compensation as MuJoCo's implicit step: a velocity-motor target and force
        bound, plus the gravity torque; a world whose joints turn non-finite or too fast is flagged
        before its command is applied and not stepped again.
        """
        n, horizon = q_cmd.shape[0], q_cmd.shape[1]
        active = [w for w in range(n) if not self.state.faults[w]]
        worlds = self.worlds
        if self.nq == 0:
            for w in active:
                try:
                    for _ in range(horizon):
                        worlds[w].step()
                except p.error:
                    self._fault(w, ENGINE_ERROR)
            self.refresh([w for w in active if not self.state.faults[w]])
            return
        # The servo loop works in Bullet's DoF order (what getJointStates, inverse dynamics and the
        # mass matrix use), so nothing is permuted per physics step; commands are permuted once here.
        # Worlds are stepped one after the other, each through all T steps and then read, so that one
        # world's Bullet data stays in the CPU cache for the whole control period.
        perm = self.dof_perm
        qc_all, qdc_all = q_cmd[:, :, perm], qd_cmd[:, :, perm]
        kp, kd = self.kp[:, perm], self.kd[:, perm]
        damping, effort, armature = self.damping[perm], self.effort[perm], self.armature[perm]
        dt = self.scene.physics.dt
        for w in active:
            reason = self._servo_world(worlds[w], qc_all[w], qdc_all[w], kp[w], kd[w], damping, armature, effort, dt)
            if reason:
                self._fault(w, reason)
            else:
                self.refresh((w,))          # while this world's data is still in the cache

    def _servo_world(self, world: World, q_cmd, qd_cmd, kp, kd, damping, armature, effort, dt: float) -> int:
        """Step one world through the T commands (DoF order); the fault reason that stopped it, or 0."""
        body, client, joints = world.robot, world.client, world.dof_joints
        nq = len(joints)
        zero = [0.0] * nq
        try:
            for k in range(q_cmd.shape[0]):
                states = p.getJointStates(body, joints, physicsClientId=client)
                q = np.array([s[0] for s in states])
                qd = np.array([s[1] for s in states])
                speed = float(np.abs(qd).max())                   # NaN when any velocity is NaN
                if not (speed < params.FAULT_JOINT_SPEED and math.isfinite(float(q.sum()))):
                    return JOINT_SPEED if math.isfinite(speed) and math.isfinite(float(q.sum())) else NONFINITE
                tau_g, tau_gc, rows = world.dof_dynamics(q.tolist(), qd.tolist(), zero)
                tau_g = np.asarray(tau_g)
                mass = np.fromiter(chain.from_iterable(rows), dtype=np.float64, count=nq * nq).reshape(nq, nq)
                cmd = servo_command(q, qd, q_cmd[k], qd_cmd[k], kp, kd, damping, armature, tau_g,
                                    np.asarray(tau_gc) - tau_g, effort, mass, dt)
                p.setJointMotorControlArray(body, joints, p.VELOCITY_CONTROL, targetVelocities=cmd.velocity.tolist(),
                                            forces=cmd.max_force.tolist(), physicsClientId=client)
                p.setJointMotorControlArray(body, joints, p.TORQUE_CONTROL, forces=cmd.torque.tolist(),
                                            physicsClientId=client)
                p.stepSimulation(physicsClientId=client)
        except p.error:
            return ENGINE_ERROR
        return 0

    # ------------------------------------------------------------- writing
    def _rebuild(self, w: int) -> None:
        """Replace world w by a fresh client with the same object, scale, mass and friction.

        After a non-finite state or an engine error Bullet's internals (contact manifolds, broadphase
        bounds, warm-start impulses) may hold NaNs that a state reset does not clear.
        """
        old = self.worlds[w]
        mass, friction = old.object_mass()[0], old.object_friction
        index, scale = old.object_index, old.object_scale
        old.close()
        new = World(self.scene, self.robot_urdf, index)
        if scale != 1.0:
            new.set_object(index, scale)
        if np.isfinite(mass) and mass > 0:
            new.set_object_mass(mass)
        new.set_object_friction(friction)
        self.worlds[w] = new

    def reset(self, ids, q, object_pose, qd, object_vel) -> None:
        for k, w in enumerate(ids):
            if self.state.faults[w] and self.state.reason[w] in (NONFINITE, ENGINE_ERROR):
                self._rebuild(w)
            world = self.worlds[w]
            if self.nq:
                world.set_joints(q[k], qd[k])
            world.set_object_state(object_pose[k], object_vel[k])
            world.detect_contacts()
            self.state.faults[w] = False
            self.state.reason[w] = 0
        self.refresh(ids)

    def set_gains(self, ids, kp, kd) -> None:
        self.kp[ids] = kp
        self.kd[ids] = kd

    def apply_object_velocity(self, ids, delta) -> None:
        for k, w in enumerate(ids):
            if self.state.faults[w]:
                continue
            pose, vel = self.worlds[w].object_state()
            self.worlds[w].set_object_state(pose, vel + delta[k])
        self.refresh([w for w in ids if not self.state.faults[w]])

    def set_object_pose(self, ids, pose) -> None:
        """Teleport the objects of worlds `ids` to `pose` (n, 7) at rest; the robot is not touched.

        A faulted world stays frozen until its reset (as for apply_object_velocity).
        """
        zero = np.zeros(6)
        moved = []
        for k, w in enumerate(ids):
            if self.state.faults[w]:
                continue
            world = self.worlds[w]
            world.set_object_state(pose[k], zero)
            world.detect_contacts()
            moved.append(w)
        self.refresh(moved)

    def set_object(self, ids, object_index, scale) -> None:
        for k, w in enumerate(ids):
            self.worlds[w].set_object(int(object_index[k]), float(scale[k]))
            self._read_object_props(w)

    def set_object_mass(self, ids, mass) -> None:
        for k, w in enumerate(ids):
            self.worlds[w].set_object_mass(float(mass[k]))
            self._read_object_props(w)

    def set_object_friction(self, ids, friction) -> None:
        for k, w in enumerate(ids):
            self.worlds[w].set_object_friction(float(friction[k]))
            self._read_object_props(w)

    def layout(self):
        """The name maps of this block's robot (None without a robot)."""
        return self.worlds[0].layout

    def contacts(self, w: int) -> Contacts:
        return self.worlds[w].contacts()

    def self_contacts(self, w: int):
        return self.worlds[w].self_contacts()

    def close(self) -> None:
        for world in self.worlds:
            world.close()

