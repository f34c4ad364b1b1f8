"""The SAPIEN 3 backend: N worlds, one PhysX CPU scene each, spread over this process and worker processes.

`num_threads` is the number of shards (processes, this one included) the worlds are split over:
0 picks one per CPU core (at most one per world), 1 keeps everything in this process. Every
state-changing call returns the shards' readouts, so the getters below answer locally.
`pd_mode` picks how Eq. 5 reaches PhysX: "drive" (implicit joint drives, default) or "torque"
(explicit joint forces); see world.py.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from bgr.backends.base import Backend, Contacts
from bgr.backends.inputs import (
    float_rows, joint_commands, object_choice, object_frictions, object_masses, object_poses, servo_gains, world_ids,
)
from bgr.backends.sapien.friction import ROBOT_FRICTION
from bgr.backends.sapien.notes import SapienFidelityWarning, warn_engine_notes
from bgr.backends.sapien.pool import ShardPool
from bgr.backends.sapien.shard import Snapshot
from bgr.backends.sapien.world import PD_MODES
from bgr.scene import SceneSpec


def _robot_urdf(scene: SceneSpec) -> str | None:
    """Path of the robot's composed URDF without <visual> elements (SAPIEN builds render data for visuals)."""
    if scene.robot is None:
        return None
    from bgr.robot.urdf import composed_urdf

    path = Path(composed_urdf(scene.robot, visuals=False))
    if not path.is_file():
        raise FileNotFoundError(f"robot {scene.robot.name!r} ({scene.robot.source}): composed URDF {path} not found")
    return str(path.resolve())


def _shard_count(num_threads: int, num_envs: int) -> int:
    if num_threads < 0:
        raise ValueError(f"num_threads: expected 0 (one shard per core) or a positive count, got {num_threads}")
    k = num_threads if num_threads > 0 else (os.cpu_count() or 1)
    return max(1, min(k, num_envs))


class SapienBackend(Backend):
    """SAPIEN 3.0 / PhysX 5 CPU, no render system; Eq. 5 SI joint PD with gravity compensation (see world.py)."""

    name = "sapien"

    def __init__(self, scene: SceneSpec, num_envs: int, *, num_threads: int = 0, seed: int = 0,
                 pd_mode: str = "drive"):
        super().__init__(scene, num_envs, num_threads=num_threads, seed=seed)
        if pd_mode not in PD_MODES:
            raise ValueError(f"pd_mode: expected one of {PD_MODES}, got {pd_mode!r}")
        self.pd_mode = pd_mode
        shards = _shard_count(self.num_threads, self.num_envs)
        self.notes = warn_engine_notes(scene)
        self._warned_low_friction = False
        self._pool = None            # close() (and __del__) stay safe if the pool fails to start
        self._pool = ShardPool(scene, self.num_envs, shards, _robot_urdf(scene), pd_mode)
        self.num_shards = self._pool.num_shards
        n, nq, nl = self.num_envs, self.nq, len(self.contact_link_names)
        self._q, self._qd = np.zeros((n, nq)), np.zeros((n, nq))
        self._obj_pose, self._obj_vel = np.zeros((n, 7)), np.zeros((n, 6))
        self._flags, self._faults = np.zeros((n, nl), dtype=bool), np.zeros(n, dtype=bool)
        self._reasons = [""] * n
        self._links: dict[str, np.ndarray] = {}
        self._store(self._pool.call_all("snapshot"))

    # -------------------------------------------------------------- helpers
    def _store(self, snaps: list) -> None:
        """Copy the shards' snapshots (None where a shard was not called) into the cached arrays."""
        for s, snap in enumerate(snaps):
            if snap is None:
                continue
            snap: Snapshot
            a, b = self._pool.starts[s], self._pool.starts[s] + self._pool.sizes[s]
            self._q[a:b], self._qd[a:b] = snap.q, snap.qd
            self._obj_pose[a:b], self._obj_vel[a:b] = snap.obj_pose, snap.obj_vel
            self._flags[a:b], self._faults[a:b] = snap.flags, snap.faults
            self._reasons[a:b] = snap.reasons
            for name, poses in snap.links.items():
                self._links.setdefault(name, np.zeros((self.num_envs, 7)))[a:b] = poses

    def _split(self, ids: np.ndarray, *arrays) -> list:
        """Per-shard argument tuples (local ids, then each array's rows for them); None for untouched shards."""
        shard = np.searchsorted(self._pool.starts, ids, side="right") - 1
        out = []
        for s in range(self.num_shards):
            sel = np.nonzero(shard == s)[0]
            if sel.size == 0:
                out.append(None)
                continue
            local = ids[sel] - self._pool.starts[s]
            out.append((local,) + tuple(None if a is None else a[sel] for a in arrays))
        return out

    # ---------------------------------------------------------------- state
    def reset(self, env_ids, q, object_pose, qd=None, object_velocity=None) -> None:
        ids = world_ids(env_ids, self.num_envs)
        n = len(ids)
        q = float_rows("reset q", q, n, self.nq)
        # Passed on as given: normalising here would change the last bits of the measured results.
        pose = object_poses("reset object_pose", object_pose, n, normalize=False)
        qd = None if qd is None else float_rows("reset qd", qd, n, self.nq)
        vel = None if object_velocity is None else float_rows("reset object_velocity", object_velocity, n, 6)
        self._store(self._pool.call("reset", self._split(ids, q, pose, qd, vel)))

    def set_gains(self, env_ids, kp, kd) -> None:
        ids = world_ids(env_ids, self.num_envs)
        kp, kd = servo_gains(kp, kd, len(ids), self.nq)
        self._pool.call("set_gains", self._split(ids, kp, kd))

    def step(self, q_cmd, qd_cmd) -> None:
        q_cmd, qd_cmd = joint_commands(q_cmd, qd_cmd, self.num_envs, self.nq)
        starts, sizes = self._pool.starts, self._pool.sizes
        args = [(q_cmd[a:a + m], qd_cmd[a:a + m]) for a, m in zip(starts, sizes)]
        self._store(self._pool.call("step", args))

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self._q.copy(), self._qd.copy()

    def object_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self._obj_pose.copy(), self._obj_vel.copy()

    def link_pose(self, link: str) -> np.ndarray:
        if link not in self._links:
            self._store(self._pool.call_all("watch", link))
        return self._links[link].copy()

    def contact_flags(self) -> np.ndarray:
        return self._flags.copy()

    def _on_world(self, method: str, env_id: int):
        """Shard.method(local index) for one world, on the shard that holds it."""
        (i,) = world_ids([env_id], self.num_envs)
        s = int(np.searchsorted(self._pool.starts, i, side="right") - 1)
        args = [None] * self.num_shards
        args[s] = (int(i - self._pool.starts[s]),)
        return self._pool.call(method, args)[s]

    def contacts(self, env_id: int) -> Contacts:
        return self._on_world("contacts", env_id)

    def self_contacts(self, env_id: int):
        return self._on_world("self_contacts", env_id)

    def faults(self) -> np.ndarray:
        return self._faults.copy()

    def fault_reason(self, env_id: int) -> str:
        """Why world `env_id` is faulted ('' if it is not)."""
        (i,) = world_ids([env_id], self.num_envs)
        return self._reasons[int(i)]

    def _on_shard0(self, method: str, *args):
        return self._pool.call(method, [args] + [None] * (self.num_shards - 1))[0]

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper joint limits (nq,) as PhysX holds them, read by joint name (joint_names order)."""
        return self._on_shard0("joint_limits")

    def raw_step_rate(self, nstep: int) -> float:
        """Steps/s of a plain SAPIEN loop (inline Eq. 5 torques, set_qf, scene.step) on a copy of world 0, here."""
        if int(nstep) < 1:
            raise ValueError(f"raw_step_rate: nstep must be >= 1, got {nstep}")
        return self._on_shard0("raw_step_rate", int(nstep))   # shard 0 lives in this process

    # ------------------------------------------------------------- objects
    def apply_object_velocity(self, env_ids, delta) -> None:
        ids = world_ids(env_ids, self.num_envs)
        delta = float_rows("apply_object_velocity delta", delta, len(ids), 6)
        self._store(self._pool.call("apply_object_velocity", self._split(ids, delta)))

    def set_object_pose(self, env_ids, pose) -> None:
        ids = world_ids(env_ids, self.num_envs)
        pose = object_poses("set_object_pose pose", pose, len(ids))
        if len(ids):
            self._store(self._pool.call("set_object_pose", self._split(ids, pose)))

    def set_object(self, env_ids, object_index, scale=None) -> None:
        ids = world_ids(env_ids, self.num_envs)
        idx, scale = object_choice(object_index, scale, len(ids), len(self.scene.objects))
        self._store(self._pool.call("set_object", self._split(ids, idx, scale)))

    def set_object_mass(self, env_ids, mass) -> None:
        ids = world_ids(env_ids, self.num_envs)
        mass = object_masses(mass, len(ids))
        self._pool.call("set_object_mass", self._split(ids, mass))

    def set_object_friction(self, env_ids, friction) -> None:
        ids = world_ids(env_ids, self.num_envs)
        friction = object_frictions(friction, len(ids))
        m = max(self.scene.table.friction, ROBOT_FRICTION)
        if self.scene.robot is not None and np.any(2.0 * friction < m) and not self._warned_low_friction:
            self._warned_low_friction = True
            warnings.warn(f"SAPIEN backend: object friction {friction.min():g} is below half of max(table, robot) "
                          f"friction {m:g}; object contacts keep it, robot-table contacts get twice it instead of "
                          f"{m:g} (PhysX averages pair frictions, see bgr.backends.sapien.friction)",
                          SapienFidelityWarning, stacklevel=2)
        self._pool.call("set_object_friction", self._split(ids, friction))

    def object_mass(self) -> np.ndarray:
        return np.concatenate(self._pool.call_all("object_mass"))

    def object_inertia(self) -> np.ndarray:
        return np.concatenate(self._pool.call_all("object_inertia"))

    def object_friction(self) -> np.ndarray:
        return np.concatenate(self._pool.call_all("object_friction"))

    def __del__(self):
        try:
            self.close()
        except Exception:   # interpreter shutdown: the pool's pipes may already be gone
            pass

    def close(self) -> None:
        if getattr(self, "_pool", None) is not None:
            self._pool.close()
            self._pool = None
