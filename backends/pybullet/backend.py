"""The PyBullet backend: N worlds, one DIRECT client each, spread over worker processes.

Semantics (see backends/base.py and docs/engines.md):
- joints: before every physics step the servo (servo.py) takes MuJoCo's implicit step of Eq. 5 for
  q_cmd[k], qd_cmd[k] (clip(PD + tau_g) with the armature on the diagonal of the mass matrix and
  kd + d implicit), without contacts; its end-of-step velocity is the target of each joint's Bullet
  velocity motor, bounded by the actuator force at that velocity or held still, and tau_g (inverse
  dynamics at zero velocity and acceleration) is applied with TORQUE_CONTROL. Bullet's solver then
  balances motors, joint limits and contacts together, so a joint stopped by a contact pushes with
  its PD force, as on MuJoCo;
- passive damping and joint limits from the spec; armature emulated as above (warned at build);
- friction and restitution: per-body coefficients chosen so Bullet's products give MuJoCo's pair values
  (Bullet's multibody restitution is unreliable and warned about when nonzero);
- worlds with a non-finite state or a joint/object faster than the thresholds in `params` are
  flagged, keep their last valid state in every reading and are not stepped until reset.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import warnings
from pathlib import Path

import numpy as np

from bgr.backends.base import Backend, Contacts
from bgr.backends.inputs import (
    float_rows, joint_commands, object_choice, object_frictions, object_masses, object_poses, servo_gains, world_ids,
    reset_inputs,
)
from bgr.backends.pybullet import params
from bgr.backends.pybullet.group import (
    FAULT_REASONS, StateArrays, WorldGroup, state_arrays, state_layout, state_nbytes,
)
from bgr.backends.pybullet.workers import WorkerPool
from bgr.backends.pybullet.world import fidelity_warnings
from bgr.scene import SceneSpec


def available_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def robot_urdf_path(scene: SceneSpec) -> str | None:
    """Path of the robot's composed URDF (what loadURDF reads); None without a robot."""
    if scene.robot is None:
        return None
    from bgr.robot.urdf import composed_urdf  # simulator-free description layer

    urdf = composed_urdf(scene.robot)
    path = Path(str(urdf))
    if not (path.suffix == ".urdf" and path.is_file()):
        raise ValueError(f"robot {scene.robot.name!r}: composed_urdf returned {str(urdf)[:80]!r}; "
                         f"the PyBullet backend needs the path of an existing .urdf file")
    return str(path)


def _blocks(num_envs: int, workers: int) -> list[tuple[int, int]]:
    """Contiguous, near-equal world ranges, one per worker."""
    edges = np.linspace(0, num_envs, workers + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


class PybulletBackend(Backend):
    """N worlds of `scene` on PyBullet over `num_threads` processes (0: one per available CPU, at most N).

    The worlds are split into contiguous blocks, one per process: block 0 is stepped in the caller's
    process, the others in worker processes (workers.py), concurrently.
    """

    name = "pybullet"

    def __init__(self, scene: SceneSpec, num_envs: int, *, num_threads: int = 0, seed: int = 0,
                 start_method: str | None = None):
        super().__init__(scene, num_envs, num_threads=num_threads, seed=seed)
        if num_threads < 0:
            raise ValueError(f"num_threads: expected >= 0, got {num_threads}")
        for msg in fidelity_warnings(scene):
            warnings.warn(msg, RuntimeWarning, stacklevel=2)
        self._urdf = robot_urdf_path(scene)
        robot = scene.robot
        self.num_workers = min(num_threads or available_cpus(), self.num_envs)
        nlinks = 0
        if self._urdf is not None:
            from bgr.robot.urdf import read_urdf   # simulator-free description layer
            nlinks = len(read_urdf(self._urdf).links)
        self._layout = state_layout(self.num_envs, self.nq, len(self.contact_link_names), max(nlinks, 1))
        object_indices = np.arange(self.num_envs) % len(scene.objects)
        self._object_index = object_indices.copy()
        self._object_scale = np.ones(self.num_envs)
        self._kp = np.tile(robot.stacked("kp"), (self.num_envs, 1)) if robot else np.zeros((self.num_envs, 0))
        self._kd = np.tile(robot.stacked("kd"), (self.num_envs, 1)) if robot else np.zeros((self.num_envs, 0))
        self._pool: WorkerPool | None = None
        self._group: WorldGroup | None = None          # the worlds stepped in this process (block 0)
        self._blocks = _blocks(self.num_envs, self.num_workers)
        if self.num_workers == 1:
            self._buffer = bytearray(state_nbytes(self._layout))
        else:
            self._buffer = mp.RawArray("b", state_nbytes(self._layout))
        self.state: StateArrays = state_arrays(self._buffer, self._layout)
        if self.num_workers > 1:
            # Blocks 1.. go to worker processes, started first (forked while this process is still lean);
            # block 0 is built and stepped here, while they build and step theirs.
            self._pool = WorkerPool(scene, self._urdf, object_indices, self._blocks[1:], self._buffer, self._layout,
                                    start_method, wait=False)
        try:
            start, stop = self._blocks[0]
            self._group = WorldGroup(scene, self._urdf, object_indices[start:stop], self.state.rows(start, stop))
            if self._pool is not None:
                self._pool.wait_ready()
        except BaseException:
            self.close()
            raise
        self._engine_layout = self._group.worlds[0].layout
        self._tracked = {robot.hand.palm.link} if robot is not None else set()

    # ---------------------------------------------------------- dispatch
    def _call(self, method: str, env_ids: np.ndarray | None, *arrays):
        """Run WorldGroup.method on the worlds `env_ids` (None: all), arrays split along the world axis.

        With workers, every block's share is sent first; block 0's is run here meanwhile; then the
        workers' replies are collected (all of them, so the pipes stay in step even after an error).
        """
        requests = {}
        for i, (start, stop) in enumerate(self._blocks):
            if env_ids is None:
                requests[i] = tuple(a[start:stop] for a in arrays)
            else:
                sel = np.flatnonzero((env_ids >= start) & (env_ids < stop))
                if len(sel):
                    requests[i] = (env_ids[sel] - start,) + tuple(a[sel] for a in arrays)
        remote = {i - 1: args for i, args in requests.items() if i > 0}
        if remote:
            self._pool.send(method, remote)
        try:
            if 0 in requests:
                getattr(self._group, method)(*requests[0])
        finally:
            if remote:
                self._pool.collect(remote)

    # ---------------------------------------------------------- state
    def reset(self, env_ids, q, object_pose, qd=None, object_velocity=None) -> None:
        ids = world_ids(env_ids, self.num_envs)
        n = len(ids)
        # The pose passed on as given: normalising here would change the last bits of the measured results.
        q, pose, qd, vel = reset_inputs(n, self.nq, q, object_pose, qd, object_velocity, normalize=False)
        if np.any(np.abs(qd) >= params.FAULT_JOINT_SPEED) or np.any(
                np.linalg.norm(vel[:, :3], axis=1) >= params.FAULT_OBJECT_SPEED) or np.any(
                np.linalg.norm(vel[:, 3:], axis=1) >= params.FAULT_OBJECT_SPIN):
            raise ValueError("reset: velocities at or above the physics-fault thresholds "
                             f"(joints {params.FAULT_JOINT_SPEED}, object {params.FAULT_OBJECT_SPEED} m/s, "
                             f"{params.FAULT_OBJECT_SPIN} rad/s)")
        if n:
            self._call("reset", ids, q, pose, qd, vel)

    def set_gains(self, env_ids, kp, kd) -> None:
        ids = world_ids(env_ids, self.num_envs)
        kp, kd = servo_gains(kp, kd, len(ids), self.nq)
        if len(ids):
            self._call("set_gains", ids, kp, kd)
            self._kp[ids], self._kd[ids] = kp, kd

    def step(self, q_cmd, qd_cmd) -> None:
        q_cmd, qd_cmd = joint_commands(q_cmd, qd_cmd, self.num_envs, self.nq)
        self._call("step", None, q_cmd, qd_cmd)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.state.q.copy(), self.state.qd.copy()

    def object_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.state.object_pose.copy(), self.state.object_vel.copy()

    def link_pose(self, link: str) -> np.ndarray:
        if self.scene.robot is None:
            raise ValueError(f"link_pose({link!r}): the scene has no robot")
        links = self._engine_layout.links
        if link not in links:
            raise KeyError(f"link_pose: {link!r} is not a robot link; links: {sorted(links)}")
        idx = links[link]
        if link not in self._tracked:
            if self._pool is not None:
                self._pool.send("track", {i: (idx,) for i in range(len(self._pool.blocks))})
            try:
                self._group.track(idx)
            finally:
                if self._pool is not None:
                    self._pool.collect(range(len(self._pool.blocks)))
            self._tracked.add(link)
        return self.state.links[:, idx + 1].copy()

    def contact_flags(self) -> np.ndarray:
        return self.state.flags.copy()

    def _on_world(self, method: str, env_id: int):
        """WorldGroup.method(local index) for one world, in this process or in its worker."""
        w = int(env_id)
        if not 0 <= w < self.num_envs:
            raise IndexError(f"{method}: env_id {env_id} not in [0, {self.num_envs})")
        for i, (start, stop) in enumerate(self._blocks):
            if start <= w < stop:
                if i == 0:
                    return getattr(self._group, method)(w - start)
                return self._pool.call(method, {i - 1: (w - start,)})[i - 1]
        raise AssertionError("unreachable")

    def contacts(self, env_id: int) -> Contacts:
        return self._on_world("contacts", env_id)

    def self_contacts(self, env_id: int):
        return self._on_world("self_contacts", env_id)

    def faults(self) -> np.ndarray:
        return self.state.faults.copy()

    def fault_reason(self, env_id: int) -> str:
        """Why world `env_id` is faulted ('' if it is not)."""
        return FAULT_REASONS[int(self.state.reason[int(env_id)])] if self.state.faults[int(env_id)] else ""

    # ---------------------------------------------------------- objects
    def apply_object_velocity(self, env_ids, delta) -> None:
        ids = world_ids(env_ids, self.num_envs)
        delta = float_rows("apply_object_velocity(delta)", delta, len(ids), 6)
        if len(ids):
            self._call("apply_object_velocity", ids, delta)

    def set_object_pose(self, env_ids, pose) -> None:
        ids = world_ids(env_ids, self.num_envs)
        pose = object_poses("set_object_pose(pose)", pose, len(ids))
        if len(ids):
            self._call("set_object_pose", ids, pose)

    def set_object(self, env_ids, object_index, scale=None) -> None:
        ids = world_ids(env_ids, self.num_envs)
        idx, scale = object_choice(object_index, scale, len(ids), len(self.scene.objects))
        if len(ids):
            self._call("set_object", ids, idx, scale)
            self._object_index[ids], self._object_scale[ids] = idx, scale

    def set_object_mass(self, env_ids, mass) -> None:
        ids = world_ids(env_ids, self.num_envs)
        mass = object_masses(mass, len(ids))
        if len(ids):
            self._call("set_object_mass", ids, mass)

    def set_object_friction(self, env_ids, friction) -> None:
        ids = world_ids(env_ids, self.num_envs)
        friction = object_frictions(friction, len(ids))
        if len(ids):
            self._call("set_object_friction", ids, friction)

    def object_mass(self) -> np.ndarray:
        return self.state.mass.copy()

    # ---------------------------------------------------------- extras (read back from the engine)
    def object_inertia(self) -> np.ndarray:
        """(num_envs, 3) principal moments of inertia of the objects as Bullet holds them, kg m^2."""
        return self.state.inertia.copy()

    def object_friction(self) -> np.ndarray:
        """(num_envs,) object friction coefficients (the bgr value, not Bullet's per-body factor)."""
        return self.state.friction.copy()

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper joint limits (nq,) as Bullet holds them, RobotSpec.joint_names order."""
        if self._engine_layout is None:
            return np.zeros(0), np.zeros(0)
        return self._engine_layout.lower.copy(), self._engine_layout.upper.copy()

    def object_assignment(self) -> tuple[np.ndarray, np.ndarray]:
        """(object index, scale) of every world, (num_envs,) each."""
        return self._object_index.copy(), self._object_scale.copy()

    def raw_step_rate(self, nstep: int) -> float:
        """Steps/s of a plain pybullet loop on a fresh copy of world 0 in this process (see bench.py).

        The copy gets world 0's object, gains and current state (joints, object pose) and holds the
        current joint positions: the same work per step as the backend, without bgr in the loop.
        """
        from bgr.backends.pybullet.bench import raw_step_rate
        from bgr.backends.pybullet.world import World

        world = World(self.scene, self._urdf, int(self._object_index[0]))
        try:
            if self._object_scale[0] != 1.0:
                world.set_object(int(self._object_index[0]), float(self._object_scale[0]))
            world.set_object_mass(float(self.state.mass[0]))
            world.set_object_friction(float(self.state.friction[0]))
            world.set_object_state(self.state.object_pose[0], self.state.object_vel[0])
            robot = self.scene.robot
            if robot is None:
                return raw_step_rate(world, *([np.zeros(0)] * 6), nstep)
            world.set_joints(self.state.q[0], self.state.qd[0])
            return raw_step_rate(world, self.state.q[0].copy(), self._kp[0], self._kd[0],
                                 robot.stacked("effort"), robot.stacked("damping"), robot.stacked("armature"), nstep)
        finally:
            world.close()

    def engine_link_names(self) -> tuple[str, ...]:
        """Every robot link name Bullet loaded (link_pose accepts these)."""
        return tuple(self._engine_layout.links) if self._engine_layout is not None else ()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None
        if self._group is not None:
            self._group.close()
            self._group = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
