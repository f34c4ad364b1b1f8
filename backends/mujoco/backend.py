"""MuJoCo backend: N worlds on `mujoco.batch.Batch`, one MjModel per world, rolled out T steps per call.

Each world runs its own model (`set_models`), compiled from the scene for its object and scale
(cached per (object index, scale)) and then edited in place for per-world gains, object mass and
friction. Joint commands become an actuator control sequence computed before the rollout, so a
control period of T physics steps is one call into C on the batch's thread pool, without the GIL.

Derived quantities (link poses, contact flags) are refreshed lazily by one position-stage
forward pass after a step or reset, so they describe the current state.
"""

from __future__ import annotations

import copy
import os
import time

import mujoco
import mujoco.batch as mjb
import numpy as np

from bgr.backends.base import Backend, Contacts, SelfContact
from bgr.backends.inputs import (
    float_rows, joint_commands, object_choice, object_frictions, object_masses, object_poses, obstacle_poses, servo_gains,
    reset_inputs, world_ids,
)
from bgr.backends.mujoco.contacts import hand_object_contacts, robot_self_contacts
from bgr.backends.mujoco.frames import to_joint_velocity, to_world_velocity
from bgr.backends.mujoco.scene import (
    SceneLayout, VariantCompiler, layout_signature, pd_actuator_params, scene_layout,
)
from bgr.scene import SceneSpec


class MujocoBackend(Backend):
    """The Backend contract on MuJoCo CPU, batched with mujoco.batch.Batch."""

    name = "mujoco"
    supports_scene_extras = True

    def __init__(self, scene: SceneSpec, num_envs: int, *, num_threads: int = 0, seed: int = 0):
        super().__init__(scene, num_envs, num_threads=num_threads, seed=seed)
        self._variants: dict[tuple[int, float], mujoco.MjModel] = {}
        self._compiler = VariantCompiler(scene)     # shared robot spec, object slots (scene.py)
        self._signature: dict[str, int] | None = None
        n = self.num_envs
        self._object_index = np.arange(n) % len(scene.objects)
        self._object_scale = np.ones(n)
        self.models: list[mujoco.MjModel] = [copy.copy(self._variant(int(i), 1.0)) for i in self._object_index]
        self.layout: SceneLayout = scene_layout(self.models[0], scene)
        self._scratch = mujoco.MjData(self.models[0])   # for mj_setConst after mass edits
        robot = scene.robot
        self._kp = np.tile(robot.stacked("kp"), (n, 1)) if robot else np.zeros((n, 0))
        self._kd = np.tile(robot.stacked("kd"), (n, 1)) if robot else np.zeros((n, 0))
        self._ctrl_q = np.zeros((n, self.nq))    # ctrl = ctrl_q * q_cmd + ctrl_qd * qd_cmd
        self._ctrl_qd = np.zeros((n, self.nq))
        self._last_q_cmd = np.zeros((n, self.nq))    # the command held after the last step / reset
        self._last_qd_cmd = np.zeros((n, self.nq))
        for i in range(n):
            self._write_gains(i)
        nthread = self.num_threads if self.num_threads > 0 else (os.cpu_count() or 1)
        self._batch = mjb.Batch(self.models[0], nsim=n, nthread=nthread)
        self._batch.set_models(self.models)
        self._qpos = self._batch.bind("qpos")
        self._qvel = self._batch.bind("qvel")
        self._ctrl = self._batch.bind("ctrl")
        self._xpos = self._batch.bind("xpos")
        self._xquat = self._batch.bind("xquat")
        self._sensordata = self._batch.bind("sensordata")
        if scene.obstacles:
            self._mocap_pos, self._mocap_quat = self._batch.bind("mocap_pos"), self._batch.bind("mocap_quat")
        self._fault = np.zeros(n, dtype=bool)
        self._fault_reason: list[str] = [""] * n
        self._stale = True
        self._links: dict[str, int] = {}
        # Start every world in a valid state: robot at home, object resting on the table (qpos0).
        self._batch.reset()
        obj = self._qpos[:, self.layout.object_qpos:self.layout.object_qpos + 7].copy()
        self.reset(np.arange(n), np.tile(robot.home, (n, 1)) if robot else np.zeros((n, 0)), obj)

    # ------------------------------------------------------------ models
    def _variant(self, object_index: int, scale: float) -> mujoco.MjModel:
        """The pristine compiled model of one (object, scale), compiled on first use and kept."""
        key = (int(object_index), float(scale))
        if key not in self._variants:
            model = self._compiler.compile(*key)
            sig = layout_signature(model)
            if self._signature is None:
                self._signature = sig
            elif sig != self._signature:
                diff = {k: (self._signature[k], v) for k, v in sig.items() if v != self._signature.get(k)}
                raise RuntimeError(f"MuJoCo backend: object {self.scene.objects[key[0]].name!r} at scale {key[1]} "
                                   f"compiles to another MjData layout than the batch's (size: (batch, it)): {diff}")
            self._variants[key] = model
        return self._variants[key]

    def model(self, env_id: int = 0) -> mujoco.MjModel:
        """World `env_id`'s compiled model (gains, object, mass, friction as set), e.g. for a raw mj_step loop."""
        return self.models[int(world_ids(env_id, self.num_envs)[0])]

    @property
    def batch(self) -> mjb.Batch:
        """The underlying mujoco.batch.Batch (advanced use: bind more fields, render a world)."""
        return self._batch

    def _write_gains(self, i: int) -> None:
        """Actuator parameters and command map of world i from its kp, kd."""
        m, act = self.models[i], self.layout.actuators
        gain, bq, bqd, self._ctrl_q[i], self._ctrl_qd[i] = pd_actuator_params(self._kp[i], self._kd[i])
        m.actuator_gainprm[act, 0] = gain
        m.actuator_biasprm[act, 0] = 0.0
        m.actuator_biasprm[act, 1] = bq
        m.actuator_biasprm[act, 2] = bqd

    # ------------------------------------------------------------- state
    def reset(self, env_ids, q, object_pose, qd=None, object_velocity=None) -> None:
        ids = world_ids(env_ids, self.num_envs)
        n, L = len(ids), self.layout
        q, pose, qd, vel = reset_inputs(n, self.nq, q, object_pose, qd, object_velocity)
        if not n:
            return
        self._batch.reset(ids, stage=int(mujoco.mjtStage.mjSTAGE_NONE))
        qpos, qvel = self._qpos, self._qvel
        qpos[np.ix_(ids, L.joint_qpos)] = q
        qvel[np.ix_(ids, L.joint_dof)] = qd
        qpos[ids, L.object_qpos:L.object_qpos + 7] = pose
        qvel[ids, L.object_dof:L.object_dof + 6] = to_joint_velocity(pose[:, 3:], vel)
        self._last_q_cmd[ids], self._last_qd_cmd[ids] = q, 0.0
        self._write_held_ctrl(ids)
        self._fault[ids] = False
        for i in ids:
            self._fault_reason[i] = ""
        self._stale = True

    def set_gains(self, env_ids, kp, kd) -> None:
        ids = world_ids(env_ids, self.num_envs)
        kp, kd = servo_gains(kp, kd, len(ids), self.nq)
        self._kp[ids], self._kd[ids] = kp, kd
        for i in ids:
            self._write_gains(int(i))
        self._write_held_ctrl(ids)   # the last command keeps acting, under the new gains
        self._batch.set_models(self.models)

    def _write_held_ctrl(self, ids: np.ndarray) -> None:
        """ctrl of worlds `ids` from their last joint command."""
        if self.nq:
            self._ctrl[np.ix_(ids, self.layout.actuators)] = (
                self._ctrl_q[ids] * self._last_q_cmd[ids] + self._ctrl_qd[ids] * self._last_qd_cmd[ids])

    def step(self, q_cmd, qd_cmd) -> None:
        q_cmd, qd_cmd = joint_commands(q_cmd, qd_cmd, self.num_envs, self.nq)
        nstep = q_cmd.shape[1]
        active = np.flatnonzero(~self._fault)
        if not active.size:
            return
        every = active.size == self.num_envs
        control = None
        if self.nq:
            ctrl = self._ctrl_q[:, None, :] * q_cmd + self._ctrl_qd[:, None, :] * qd_cmd
            control = np.zeros((self.num_envs, nstep, self.models[0].nu))
            control[:, :, self.layout.actuators] = ctrl
            if not every:
                control = control[active]
        self._last_q_cmd[active], self._last_qd_cmd[active] = q_cmd[active, -1], qd_cmd[active, -1]
        warn0 = self._batch.warning[:, :, 1].sum(axis=1)
        try:
            self._batch.rollout(nstep, control=control, record=(), ids=None if every else active)
        except mjb.SimulationError as exc:
            for i in np.asarray(exc.ids):
                self._mark_fault(int(i), f"SimulationError: {self._batch.error(int(i))}")
        warn1 = self._batch.warning[:, :, 1].sum(axis=1)
        for i in active[warn1[active] > warn0[active]]:
            names = [w.name for w, c in zip(mujoco.mjtWarning.__members__.values(), self._batch.warning[i, :, 1]) if c]
            self._mark_fault(int(i), f"MuJoCo warning {', '.join(names)}")
        bad = ~(np.isfinite(self._qpos[active]).all(axis=1) & np.isfinite(self._qvel[active]).all(axis=1))
        for i in active[bad]:
            self._mark_fault(int(i), "non-finite state")
        self._stale = True

    def _mark_fault(self, i: int, reason: str) -> None:
        self._fault[i] = True
        if not self._fault_reason[i]:
            self._fault_reason[i] = reason

    def fault_reason(self, env_id: int) -> str:
        """Why world `env_id` is faulted ('' if it is not)."""
        return self._fault_reason[int(env_id)]

    def _refresh(self) -> None:
        """Kinematics and contact sensors at the current state (one position-stage forward pass)."""
        if self._stale:
            active = np.flatnonzero(~self._fault)   # faulted worlds keep their last derived values
            if active.size:
                ids = None if active.size == self.num_envs else active
                self._batch.forward(ids, stage=int(mujoco.mjtStage.mjSTAGE_POS))
            self._stale = False

    def joint_state(self):
        L = self.layout
        return self._qpos[:, L.joint_qpos].copy(), self._qvel[:, L.joint_dof].copy()

    def object_state(self):
        L = self.layout
        pose = self._qpos[:, L.object_qpos:L.object_qpos + 7].copy()
        return pose, to_world_velocity(pose[:, 3:], self._qvel[:, L.object_dof:L.object_dof + 6])

    def link_pose(self, link: str) -> np.ndarray:
        if link not in self._links:
            bid = mujoco.mj_name2id(self.models[0], mujoco.mjtObj.mjOBJ_BODY, link)
            if bid < 0 or (bid not in set(self.layout.robot_bodies.tolist())):
                raise KeyError(f"link_pose: {link!r} is not a robot link of the model")
            self._links[link] = bid
        self._refresh()
        b = self._links[link]
        return np.concatenate([self._xpos[:, b], self._xquat[:, b]], axis=1)

    def contact_flags(self) -> np.ndarray:
        self._refresh()
        return self._sensordata[:, self.layout.contact_sensor_adr] > 0

    def set_obstacle_poses(self, env_ids, poses) -> None:
        ids = world_ids(env_ids, self.num_envs)
        poses = obstacle_poses(poses, len(ids), len(self.scene.obstacles))
        mocap = self.layout.obstacle_mocap
        if mocap.size:
            self._mocap_pos[np.ix_(ids, mocap)] = poses[..., :3]
            self._mocap_quat[np.ix_(ids, mocap)] = poses[..., 3:]
        self._stale = True

    def obstacle_contact_flags(self) -> np.ndarray:
        if not self.scene.obstacles:
            return super().obstacle_contact_flags()
        self._refresh()
        return self._sensordata[:, self.layout.obstacle_sensor_adr] > 0

    def contacts(self, env_id: int) -> Contacts:
        i = int(world_ids(env_id, self.num_envs)[0])
        d = self._batch.get_data(i)
        mujoco.mj_forward(self.models[i], d)
        return hand_object_contacts(self.models[i], d, self.layout)

    def self_contacts(self, env_id: int) -> tuple[SelfContact, ...]:
        i = int(world_ids(env_id, self.num_envs)[0])
        d = self._batch.get_data(i)
        mujoco.mj_forward(self.models[i], d)
        return robot_self_contacts(self.models[i], d, self.layout)

    def faults(self) -> np.ndarray:
        return self._fault.copy()

    # ----------------------------------------------------------- objects
    def apply_object_velocity(self, env_ids, delta) -> None:
        ids = world_ids(env_ids, self.num_envs)
        delta = float_rows("apply_object_velocity(delta)", delta, len(ids), 6)
        _, vel = self.object_state()
        L = self.layout
        quat = self._qpos[ids, L.object_qpos + 3:L.object_qpos + 7]
        self._qvel[ids, L.object_dof:L.object_dof + 6] = to_joint_velocity(quat, vel[ids] + delta)

    def set_object_pose(self, env_ids, pose) -> None:
        ids = world_ids(env_ids, self.num_envs)
        pose = object_poses("set_object_pose(pose)", pose, len(ids))
        L = self.layout
        self._qpos[ids, L.object_qpos:L.object_qpos + 7] = pose
        self._qvel[ids, L.object_dof:L.object_dof + 6] = 0.0
        self._stale = True

    def set_object(self, env_ids, object_index, scale=None) -> None:
        ids = world_ids(env_ids, self.num_envs)
        idx, sc = object_choice(object_index, scale, len(ids), len(self.scene.objects))
        for i, k, s in zip(ids, idx, sc):
            self.models[i] = copy.copy(self._variant(int(k), float(s)))
            self._object_index[i], self._object_scale[i] = k, s
            self._write_gains(int(i))
        self._batch.set_models(self.models)
        self._stale = True

    def set_object_mass(self, env_ids, mass) -> None:
        ids = world_ids(env_ids, self.num_envs)
        mass = object_masses(mass, len(ids))
        b = self.layout.object_body
        for i, mi in zip(ids, mass):
            m = self.models[i]
            ratio = mi / m.body_mass[b]
            m.body_mass[b] = mi
            m.body_inertia[b] *= ratio
            mujoco.mj_setConst(m, self._scratch)
        self._batch.set_models(self.models)

    def set_object_friction(self, env_ids, friction) -> None:
        ids = world_ids(env_ids, self.num_envs)
        friction = object_frictions(friction, len(ids))
        g = self.layout.object_geoms          # every part of a compound (and the disabled slots)
        for i, f in zip(ids, friction):
            self.models[i].geom_friction[g, 0] = f
        self._batch.set_models(self.models)

    def object_mass(self) -> np.ndarray:
        b = self.layout.object_body
        return np.array([m.body_mass[b] for m in self.models])

    def object_friction(self) -> np.ndarray:
        return np.array([m.geom_friction[self.layout.object_geom, 0] for m in self.models])

    def object_inertia(self) -> np.ndarray:
        b = self.layout.object_body
        return np.array([m.body_inertia[b] for m in self.models])

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        rng = self.models[0].jnt_range[self.layout.joint_ids]
        return rng[:, 0].copy(), rng[:, 1].copy()

    def raw_step_rate(self, nstep: int) -> float:
        """Plain `mj_step` loop on a copy of world 0's model and state (actuators do the PD: no Python per step)."""
        if nstep < 1:
            raise ValueError(f"raw_step_rate: nstep must be >= 1, got {nstep}")
        m = copy.copy(self.models[0])
        d = self._batch.get_data(0)
        step = mujoco.mj_step
        t0 = time.perf_counter()
        for _ in range(nstep):
            step(m, d)
        return nstep / (time.perf_counter() - t0)

    def object_assignment(self) -> tuple[np.ndarray, np.ndarray]:
        """(object index, scale) of every world, (num_envs,) each."""
        return self._object_index.copy(), self._object_scale.copy()

    # ------------------------------------------------------ exact resume
    supports_state = True
    _STATE_FIELDS = ("qpos", "qvel", "act", "qacc_warmstart", "ctrl", "time", "qfrc_applied", "xfrc_applied")

    def get_state(self) -> dict[str, np.ndarray]:
        """Per-world object, mass, friction, gains, held command, faults and MuJoCo's integration state."""
        g, b = self.layout.object_geom, self.layout.object_body
        state = {"object_index": self._object_index.copy(), "object_scale": self._object_scale.copy(),
                 "object_mass": np.array([m.body_mass[b] for m in self.models]),
                 "object_friction": np.array([m.geom_friction[g, 0] for m in self.models]),
                 "kp": self._kp.copy(), "kd": self._kd.copy(),
                 "last_q_cmd": self._last_q_cmd.copy(), "last_qd_cmd": self._last_qd_cmd.copy(),
                 "fault": self._fault.copy()}
        state.update({f"data.{f}": self._batch.bind(f).copy() for f in self._STATE_FIELDS})
        return state

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        expected = {"object_index", "object_scale", "object_mass", "object_friction", "kp", "kd", "last_q_cmd",
                    "last_qd_cmd", "fault", *(f"data.{f}" for f in self._STATE_FIELDS)}
        if set(state) != expected:
            raise ValueError(f"set_state: expected keys {sorted(expected)}, got {sorted(state)}")
        ids = np.arange(self.num_envs)
        self.set_object(ids, state["object_index"], state["object_scale"])
        self.set_object_mass(ids, state["object_mass"])
        self.set_object_friction(ids, state["object_friction"])
        self.set_gains(ids, state["kp"], state["kd"])
        self._last_q_cmd[:], self._last_qd_cmd[:] = state["last_q_cmd"], state["last_qd_cmd"]
        for f in self._STATE_FIELDS:
            dst, src = self._batch.bind(f), np.asarray(state[f"data.{f}"])
            if src.shape != dst.shape:
                raise ValueError(f"set_state(data.{f}): expected shape {dst.shape}, got {src.shape}")
            dst[...] = src
        self._fault[:] = state["fault"]
        self._fault_reason = ["restored fault" if f else "" for f in self._fault]
        self._stale = True

    def close(self) -> None:
        self._batch = None
