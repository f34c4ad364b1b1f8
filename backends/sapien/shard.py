"""A contiguous block of bgr worlds served by one process; every call is batched over its local worlds.

After each state-changing call the shard returns a `Snapshot` of everything the backend reads every
control step (joints, object, contact flags, faults, watched link poses), so that reads cost no
round trip to a worker process.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bgr.backends.base import Contacts
from bgr.backends.sapien.world import SapienWorld
from bgr.scene import SceneSpec


@dataclass
class Snapshot:
    """Readouts of n local worlds after a call."""

    q: np.ndarray           # (n, nq)
    qd: np.ndarray          # (n, nq)
    obj_pose: np.ndarray    # (n, 7)
    obj_vel: np.ndarray     # (n, 6)
    flags: np.ndarray       # (n, L) bool
    faults: np.ndarray      # (n,) bool
    reasons: list           # (n,) why each faulted world faulted ('' where it did not)
    links: dict             # link name -> (n, 7)


class WorldShard:
    """Worlds `env_ids` of `scene` (world i starts with object i % len(objects))."""

    def __init__(self, scene: SceneSpec, env_ids: np.ndarray, robot_urdf: str | None, pd_mode: str = "drive"):
        self.scene = scene
        self.env_ids = np.asarray(env_ids, dtype=np.int64)
        self.worlds = [SapienWorld(scene, scene.objects[int(i) % len(scene.objects)], robot_urdf, pd_mode)
                       for i in self.env_ids]
        self.watched: list[str] = []

    def __len__(self) -> int:
        return len(self.worlds)

    # ------------------------------------------------------------ readouts
    def snapshot(self) -> Snapshot:
        n = len(self.worlds)
        nq = self.worlds[0].nq
        q, qd = np.zeros((n, nq)), np.zeros((n, nq))
        pose, vel = np.zeros((n, 7)), np.zeros((n, 6))
        flags = np.zeros((n, len(self.worlds[0].contact_index)), dtype=bool)
        faults = np.zeros(n, dtype=bool)
        links = {name: np.zeros((n, 7)) for name in self.watched}
        for i, w in enumerate(self.worlds):
            q[i], qd[i] = w.joint_state()
            pose[i], vel[i] = w.object_state()
            flags[i] = w.contact_flags()
            faults[i] = w.faulted
            for name in self.watched:
                links[name][i] = w.link_pose(name)
        return Snapshot(q, qd, pose, vel, flags, faults, [w.fault_reason for w in self.worlds], links)

    def watch(self, name: str) -> Snapshot:
        """Report link `name`'s pose in every snapshot from now on."""
        self.worlds[0].link_pose(name)   # raises a clear error for unknown links
        if name not in self.watched:
            self.watched.append(name)
        return self.snapshot()

    def contacts(self, local: int) -> Contacts:
        return self.worlds[local].contacts()

    def self_contacts(self, local: int):
        return self.worlds[local].self_contacts()

    def object_mass(self) -> np.ndarray:
        return np.array([w.object_mass() for w in self.worlds])

    def object_friction(self) -> np.ndarray:
        return np.array([w.object_friction() for w in self.worlds])

    def object_inertia(self) -> np.ndarray:
        return np.array([w.object_inertia() for w in self.worlds]).reshape(len(self.worlds), 3)

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return self.worlds[0].joint_limits()

    def raw_step_rate(self, nstep: int) -> float:
        """Steps/s of a plain SAPIEN loop on a fresh copy of world 0 (same object, gains and state)."""
        from bgr.backends.sapien.bench import raw_step_rate
        return raw_step_rate(self.worlds[0], nstep)

    # ------------------------------------------------------------- commands
    def step(self, q_cmd: np.ndarray, qd_cmd: np.ndarray) -> Snapshot:
        for i, w in enumerate(self.worlds):
            w.step(q_cmd[i], qd_cmd[i])
        return self.snapshot()

    def reset(self, local, q, object_pose, qd, object_velocity) -> Snapshot:
        for k, i in enumerate(local):
            self.worlds[i].reset(q[k], object_pose[k], None if qd is None else qd[k],
                                 None if object_velocity is None else object_velocity[k])
        return self.snapshot()

    def set_gains(self, local, kp, kd) -> None:
        for k, i in enumerate(local):
            self.worlds[i].set_gains(kp[k], kd[k])

    def apply_object_velocity(self, local, delta) -> Snapshot:
        for k, i in enumerate(local):
            w = self.worlds[i]
            w.set_object_velocity(w.object_state()[1] + delta[k])
        return self.snapshot()

    def set_object_pose(self, local, pose) -> Snapshot:
        for k, i in enumerate(local):
            self.worlds[i].set_object_pose(pose[k])
        return self.snapshot()

    def set_object(self, local, object_index, scale) -> Snapshot:
        for k, i in enumerate(local):
            self.worlds[i].set_object(self.scene.objects[int(object_index[k])].scaled(float(scale[k])))
        return self.snapshot()

    def set_object_mass(self, local, mass) -> None:
        for k, i in enumerate(local):
            self.worlds[i].set_object_mass(float(mass[k]))

    def set_object_friction(self, local, friction) -> None:
        for k, i in enumerate(local):
            self.worlds[i].set_object_friction(float(friction[k]))
