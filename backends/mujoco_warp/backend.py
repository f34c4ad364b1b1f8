"""MuJoCo Warp backend: N worlds of one scene in one `mujoco_warp` Model/Data, stepped by Warp kernels.

The model is the MuJoCo backend's scene (backends/mujoco/scene.py: robot, table, actuators, contact
sensors, contact softness, socket), compiled once as a *union*: the object body holds the geoms of
every (object, scale) variant in use. A world shows its variant by keeping that variant's geoms in
place and moving the others 1 km out of the body (per-world `geom_pos`); mass, centre of mass,
inertia, friction and the servo gains are per-world model fields (`put_model(batch_sizes=...)`). A
variant not yet in the union recompiles it once and carries every world's state over.

The servo (Eq. 5) is MuJoCo's: "general" actuators with gain kp and bias (-kp, -kd), commanded
through `pd_actuator_params` exactly as the MuJoCo backend does, so tau = clip(kp (q_cmd - q) +
kd (qd_cmd - qd) + tau_g) with the implicit damping of `implicitfast`.

Faults, per world, checked after every `step` call: MuJoCo's own validity bounds (a non-finite or
> 1e10 qpos, qvel or qacc: what MuJoCo reports as BADQPOS / BADQVEL / BADQACC), and Warp's
buffer overflows (`Data.overflow`): constraint rows beyond `njmax` (per world), contacts beyond the
shared contact buffer (`naconmax`, shared by all worlds, so every world is faulted: any of them may
have lost contacts), and the collision pipeline's other buffers. Nothing is clipped silently.
A faulted world is parked (robot at home, object 10 km away, at rest) so that it cannot fill the
shared buffers, and its readings stay frozen at the fault until it is reset.

Arrays are float32 on the device (Warp's MuJoCo is single precision); the contract's numpy arrays
are float64.
"""

from __future__ import annotations

import copy
import time

import mujoco
import mujoco_warp as mjw
import numpy as np
import warp as wp

from bgr.backends.base import Backend, Contacts, SelfContact
from bgr.backends.inputs import (
    float_rows, joint_commands, object_choice, object_frictions, object_masses, object_poses, obstacle_poses, servo_gains,
    reset_inputs, world_ids,
)
from bgr.backends.mujoco.contacts import hand_object_contacts, robot_self_contacts
from bgr.backends.mujoco.frames import to_joint_velocity, to_world_velocity
from bgr.backends.mujoco.scene import (
    VariantCompiler, object_parts, object_rest_pose, pd_actuator_params, scene_layout, union_geom_name,
)
from bgr.backends.mujoco_warp.runtime import HostMirror, resolve_device, start
from bgr.objects.mesh import object_inertia
from bgr.scene import SceneSpec

FAR = 1000.0             # m: where a world's unused variant geoms sit, in the object's frame
PARK_OFFSET = 1.0e4      # m: a faulted world's object is parked this far along x
VALID_BOUND = 1e10       # MuJoCo's mjMAXVAL: beyond it (or non-finite) MuJoCo flags BADQPOS / BADQVEL / BADQACC

# Data.overflow bits that mean a buffer was too small (results incomplete): faults. ITERATIONS and
# LS_ITERATIONS only say the solver used all its iterations, which MuJoCo's CPU solver does without a warning.
_OVERFLOW_FAULTS = {
    mjw.OverflowType.NEFC: "constraint rows beyond njmax = {njmax} in this world",
    mjw.OverflowType.NJMAX_NNZ: "constraint Jacobian non-zeros beyond njmax_nnz",
    mjw.OverflowType.BROADPHASE: "collision candidates beyond the shared contact buffer naconmax = {naconmax} "
                                 "(all worlds; every world is faulted)",
    mjw.OverflowType.NARROWPHASE: "contacts beyond the shared contact buffer naconmax = {naconmax} "
                                  "(all worlds; every world is faulted)",
    mjw.OverflowType.CCD: "convex collision contacts beyond naccdmax",
    mjw.OverflowType.HFIELD: "height-field contacts beyond their buffer",
    mjw.OverflowType.CONTACT_MATCH: "contact-sensor matches beyond their buffer",
    mjw.OverflowType.NVMAX: "active dofs beyond nvmax",
    mjw.OverflowType.EPA_HORIZON: "EPA horizon buffer overflow",
    mjw.OverflowType.TACTILE: "tactile collision pairs beyond their buffer",
}
_FAULT_MASK = int(sum(int(k) for k in _OVERFLOW_FAULTS))

# Per-world model fields (leading world axis on the device).
_BATCHED = ("geom_pos", "geom_friction", "body_mass", "body_inertia", "body_ipos", "body_iquat", "body_subtreemass",
            "body_invweight0", "dof_invweight0", "actuator_gainprm", "actuator_biasprm", "qpos0")
_STATE_FIELDS = ("qpos", "qvel", "act", "qacc_warmstart", "ctrl", "time", "qfrc_applied", "xfrc_applied",
                 "mocap_pos", "mocap_quat")

DEFAULT_NCONMAX = 96     # contacts per world (the buffer holds nconmax * num_envs, shared)
DEFAULT_NJMAX = 400      # constraint rows per world (elliptic contacts take 3 rows each, plus joint limits)


def overflow_reason(bits: int, naconmax: int, njmax: int) -> str:
    """The faults among Warp's overflow bits of one world, in words ('' if none)."""
    return "; ".join(f"MuJoCo Warp {flag.name} overflow: {text.format(naconmax=naconmax, njmax=njmax)}"
                     for flag, text in _OVERFLOW_FAULTS.items() if bits & int(flag))


class MujocoWarpBackend(Backend):
    """The Backend contract on MuJoCo Warp: one batched model and data on a Warp device (CPU or CUDA)."""

    name = "mujoco_warp"
    supports_scene_extras = True

    def __init__(self, scene: SceneSpec, num_envs: int, *, num_threads: int = 0, seed: int = 0,
                 device: str | None = None, nconmax: int = DEFAULT_NCONMAX, njmax: int = DEFAULT_NJMAX):
        """num_threads has no effect: Warp runs its CPU kernels on one thread (docs/engines.md)."""
        super().__init__(scene, num_envs, num_threads=num_threads, seed=seed)
        if int(nconmax) < 1 or int(njmax) < 1:
            raise ValueError(f"nconmax, njmax: expected positive integers, got {nconmax}, {njmax}")
        self._device = resolve_device(device)
        self._mirror = HostMirror(self._device)
        self.nconmax, self.njmax = int(nconmax), int(njmax)
        n = self.num_envs
        self._compiler = VariantCompiler(scene)
        self._variants: list[tuple[int, float]] = [(k, 1.0) for k in range(len(scene.objects))]
        self._variant_of = np.arange(n) % len(scene.objects)      # index into _variants
        robot = scene.robot
        self._kp = np.tile(robot.stacked("kp"), (n, 1)) if robot else np.zeros((n, 0))
        self._kd = np.tile(robot.stacked("kd"), (n, 1)) if robot else np.zeros((n, 0))
        self._ctrl_q = np.zeros((n, self.nq))
        self._ctrl_qd = np.zeros((n, self.nq))
        self._last_q_cmd = np.zeros((n, self.nq))
        self._last_qd_cmd = np.zeros((n, self.nq))
        self._home = robot.home.astype(float) if robot else np.zeros(0)
        self._fault = np.zeros(n, dtype=bool)
        self._fault_reason: list[str] = [""] * n
        self._frozen: dict[int, dict[str, np.ndarray]] = {}
        self._links: dict[str, int] = {}
        self._mass = np.zeros(n)
        self._inertia = np.zeros((n, 3))
        self._friction = np.zeros(n)
        self._build(carry=None)
        for v in range(len(self._variants)):       # every world's variant defaults: mass and friction of the spec
            ids = np.flatnonzero(self._variant_of == v)
            self._mass[ids], self._inertia[ids] = self._variant_mass(v)
            self._friction[ids] = self._variant_object(v).friction
        self._write_world_params(np.arange(n))
        obj = np.array([object_rest_pose(scene.table, self._variant_object(v)) for v in self._variant_of])
        self.reset(np.arange(n), np.tile(self._home, (n, 1)), obj)

    # ------------------------------------------------------------ models
    def _variant_object(self, v: int):
        k, s = self._variants[v]
        return self.scene.objects[k].scaled(s)

    def _variant_mass(self, v: int) -> tuple[float, np.ndarray]:
        obj = self._variant_object(v)
        return float(obj.mass), np.asarray(object_inertia(obj).moments, dtype=float)

    def _build(self, carry: dict[str, np.ndarray] | None) -> None:
        """Compile the union of `_variants`, put it on the device with one data of num_envs worlds (state `carry`)."""
        self.host_model = self._compiler.compile_union(self._variants)
        self.layout = scene_layout(self.host_model, self.scene)
        m = self.host_model
        self._variant_geoms = []
        for v, (k, s) in enumerate(self._variants):
            parts = object_parts(self.scene.objects[k].scaled(s))
            self._variant_geoms.append(np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, union_geom_name(v, p))
                                                 for p in range(len(parts))], dtype=int))
        self._geom_pos0 = m.geom_pos.copy()
        n = self.num_envs
        with wp.ScopedDevice(self._device):
            self.model = mjw.put_model(m, batch_sizes={f: n for f in _BATCHED})
            self.model.opt.warn_overflow = 0          # overflows are read from Data.overflow and reported as faults
            self.data = mjw.make_data(m, nworld=n, nconmax=self.nconmax, njmax=self.njmax)
        self._ctrl_seq = None
        if carry is not None:
            for f, value in carry.items():
                self._mirror.edit(getattr(self.data, f), lambda h, value=value: h.__setitem__(Ellipsis, value))
        self._stale = True

    def _ensure_variants(self, keys: list[tuple[int, float]]) -> np.ndarray:
        """Variant indices of (object, scale) keys, recompiling the union once if some are new."""
        new = [k for k in dict.fromkeys(keys) if k not in self._variants]
        if new:
            carry = {f: self._mirror.read(getattr(self.data, f)).copy() for f in _STATE_FIELDS}
            self._variants += new
            self._build(carry)
            self._write_world_params(np.arange(self.num_envs))
        index = {k: v for v, k in enumerate(self._variants)}
        return np.array([index[k] for k in keys], dtype=int)

    def _write_world_params(self, ids: np.ndarray) -> None:
        """Per-world model fields of worlds `ids`: visible variant, mass properties, friction, servo gains."""
        if not ids.size:
            return
        m, L = self.model, self.layout
        b = L.object_body
        far = np.array([0.0, 0.0, -FAR])

        def geoms(h):
            for i in ids:
                h[i] = self._geom_pos0
                h[i, L.object_geoms] = far
                g = self._variant_geoms[self._variant_of[i]]
                h[i, g] = self._geom_pos0[g]

        self._mirror.edit(m.geom_pos, geoms)
        com = np.array([object_inertia(self._variant_object(v)).com for v in self._variant_of[ids]], dtype=float)
        iquat = np.array([object_inertia(self._variant_object(v)).quat for v in self._variant_of[ids]], dtype=float)
        self._mirror.edit(m.body_mass, lambda h: h.__setitem__((ids, b), self._mass[ids]))
        self._mirror.edit(m.body_inertia, lambda h: h.__setitem__((ids, b), self._inertia[ids]))
        self._mirror.edit(m.body_ipos, lambda h: h.__setitem__((ids, b), com))
        self._mirror.edit(m.body_iquat, lambda h: h.__setitem__((ids, b), iquat))
        self._mirror.edit(m.geom_friction, lambda h: h.__setitem__((ids[:, None], L.object_geoms[None, :], 0),
                                                                    self._friction[ids][:, None]))
        rest = np.array([object_rest_pose(self.scene.table, self._variant_object(v)) for v in self._variant_of[ids]])
        self._mirror.edit(m.qpos0, lambda h: h.__setitem__((ids, slice(L.object_qpos, L.object_qpos + 7)), rest))
        self._write_gains(ids)
        with wp.ScopedDevice(self._device):
            mjw.set_const(self.model, self.data)      # subtree masses, inverse weights (contact regularisation)
        self._stale = True

    def _write_gains(self, ids: np.ndarray) -> None:
        """Actuator gain and bias of worlds `ids` from their kp, kd (the MuJoCo backend's map, pd_actuator_params)."""
        if not self.nq:
            return
        act = self.layout.actuators
        gain, bq, bqd, self._ctrl_q[ids], self._ctrl_qd[ids] = pd_actuator_params(self._kp[ids], self._kd[ids])

        def gainprm(h):
            h[ids[:, None], act[None, :], 0] = gain

        def biasprm(h):
            h[ids[:, None], act[None, :], 0] = 0.0
            h[ids[:, None], act[None, :], 1] = bq
            h[ids[:, None], act[None, :], 2] = bqd

        self._mirror.edit(self.model.actuator_gainprm, gainprm)
        self._mirror.edit(self.model.actuator_biasprm, biasprm)

    @property
    def device(self) -> str:
        return str(self._device)

    def host_world_model(self, env_id: int = 0) -> mujoco.MjModel:
        """An MjModel of world `env_id` as the device holds it (its variant, mass, friction, gains), for host-side use."""
        i = int(world_ids(env_id, self.num_envs)[0])
        mm = copy.copy(self.host_model)
        for f in _BATCHED:
            getattr(mm, f)[...] = self._mirror.read(getattr(self.model, f))[i].reshape(getattr(mm, f).shape)
        return mm

    # ------------------------------------------------------------- state
    def reset(self, env_ids, q, object_pose, qd=None, object_velocity=None) -> None:
        ids = world_ids(env_ids, self.num_envs)
        n, L = len(ids), self.layout
        q, pose, qd, vel = reset_inputs(n, self.nq, q, object_pose, qd, object_velocity)
        if not n:
            return
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[ids] = True
        with wp.ScopedDevice(self._device):
            mjw.reset_data(self.model, self.data, reset=wp.array(mask, dtype=bool))
        jvel = to_joint_velocity(pose[:, 3:], vel)

        def qpos(h):
            h[np.ix_(ids, L.joint_qpos)] = q
            h[ids, L.object_qpos:L.object_qpos + 7] = pose

        def qvel(h):
            h[np.ix_(ids, L.joint_dof)] = qd
            h[ids, L.object_dof:L.object_dof + 6] = jvel

        self._mirror.edit(self.data.qpos, qpos)
        self._mirror.edit(self.data.qvel, qvel)
        self._last_q_cmd[ids], self._last_qd_cmd[ids] = q, 0.0
        self._write_held_ctrl(ids)
        self._fault[ids] = False
        for i in ids:
            self._fault_reason[i] = ""
            self._frozen.pop(int(i), None)
        self._stale = True

    def set_gains(self, env_ids, kp, kd) -> None:
        ids = world_ids(env_ids, self.num_envs)
        kp, kd = servo_gains(kp, kd, len(ids), self.nq)
        self._kp[ids], self._kd[ids] = kp, kd
        self._write_gains(ids)
        self._write_held_ctrl(ids)   # the last command keeps acting, under the new gains

    def _write_held_ctrl(self, ids: np.ndarray) -> None:
        if self.nq and ids.size:
            value = self._ctrl_q[ids] * self._last_q_cmd[ids] + self._ctrl_qd[ids] * self._last_qd_cmd[ids]
            self._mirror.edit(self.data.ctrl, lambda h: h.__setitem__(np.ix_(ids, self.layout.actuators), value))

    def _park(self, ids: np.ndarray) -> None:
        """Faulted worlds `ids`: robot held at home, object far away, everything at rest (cannot fill shared buffers)."""
        L = self.layout

        def qpos(h):
            h[np.ix_(ids, L.joint_qpos)] = self._home
            h[ids, L.object_qpos:L.object_qpos + 7] = [PARK_OFFSET, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]

        self._mirror.edit(self.data.qpos, qpos)
        self._mirror.edit(self.data.qvel, lambda h: h.__setitem__(ids, 0.0))
        self._mirror.edit(self.data.qacc_warmstart, lambda h: h.__setitem__(ids, 0.0))

    def step(self, q_cmd, qd_cmd) -> None:
        q_cmd, qd_cmd = joint_commands(q_cmd, qd_cmd, self.num_envs, self.nq)
        nstep = q_cmd.shape[1]
        active = ~self._fault
        if not active.any():
            return
        parked = np.flatnonzero(~active)
        if parked.size:
            self._park(parked)
        nu = self.host_model.nu
        control = np.zeros((nstep, self.num_envs, nu), dtype=np.float32)
        if self.nq:
            ctrl = self._ctrl_q[:, None, :] * q_cmd + self._ctrl_qd[:, None, :] * qd_cmd
            if parked.size:
                ctrl[parked] = (self._ctrl_q[parked] * self._home)[:, None, :]
            control[:, :, self.layout.actuators] = np.swapaxes(ctrl, 0, 1)
        self._last_q_cmd[active], self._last_qd_cmd[active] = q_cmd[active, -1], qd_cmd[active, -1]
        block = self.num_envs * nu
        with wp.ScopedDevice(self._device):
            seq = wp.array(control.reshape(nstep * self.num_envs, nu) if nu else control, dtype=wp.float32)
            for k in range(nstep):
                if nu:
                    wp.copy(self.data.ctrl, seq, 0, k * block, block)
                mjw.step(self.model, self.data)
        self._stale = True
        self._check_faults(np.flatnonzero(active))

    def _check_faults(self, ids: np.ndarray) -> None:
        """Flag worlds `ids` whose state left MuJoCo's validity bounds or whose buffers overflowed; freeze them."""
        read = self._mirror.read
        overflow = read(self.data.overflow)
        bad = {}
        for name, field in (("BADQPOS", "qpos"), ("BADQVEL", "qvel"), ("BADQACC", "qacc")):
            x = read(getattr(self.data, field))[ids]
            bad[name] = ~(np.isfinite(x) & (np.abs(x) <= VALID_BOUND)).all(axis=1) if x.shape[1] else np.zeros(len(ids), bool)
        new = []
        for r, i in enumerate(ids):
            reasons = [f"{name}: non-finite or beyond {VALID_BOUND:g}" for name, b in bad.items() if b[r]]
            text = overflow_reason(int(overflow[i]) & _FAULT_MASK, self.data.naconmax, self.njmax)
            if text:
                reasons.append(text)
            if reasons:
                self._fault[i] = True
                self._fault_reason[i] = "; ".join(reasons)
                new.append(int(i))
        if new:
            self._refresh()
            snap = {f: read(getattr(self.data, f)) for f in ("qpos", "qvel", "xpos", "xquat", "sensordata")}
            for i in new:
                self._frozen[i] = {f: v[i].copy() for f, v in snap.items()}

    def fault_reason(self, env_id: int) -> str:
        return self._fault_reason[int(env_id)]

    def faults(self) -> np.ndarray:
        return self._fault.copy()

    def _refresh(self) -> None:
        """Kinematics, contacts and sensors at the current state (one forward pass of every world)."""
        if self._stale:
            with wp.ScopedDevice(self._device):
                mjw.forward(self.model, self.data)
            self._stale = False

    def _read(self, field: str) -> np.ndarray:
        """A float64 copy of a Data field with the frozen rows of faulted worlds."""
        out = np.asarray(self._mirror.read(getattr(self.data, field)), dtype=np.float64).copy()
        for i, snap in self._frozen.items():
            out[i] = snap[field]
        return out

    def joint_state(self):
        L = self.layout
        return self._read("qpos")[:, L.joint_qpos], self._read("qvel")[:, L.joint_dof]

    def object_state(self):
        L = self.layout
        pose = self._read("qpos")[:, L.object_qpos:L.object_qpos + 7]
        return pose, to_world_velocity(pose[:, 3:], self._read("qvel")[:, L.object_dof:L.object_dof + 6])

    def link_pose(self, link: str) -> np.ndarray:
        if link not in self._links:
            bid = mujoco.mj_name2id(self.host_model, mujoco.mjtObj.mjOBJ_BODY, link)
            if bid < 0 or (bid not in set(self.layout.robot_bodies.tolist())):
                raise KeyError(f"link_pose: {link!r} is not a robot link of the model")
            self._links[link] = bid
        self._refresh()
        b = self._links[link]
        return np.concatenate([self._read("xpos")[:, b], self._read("xquat")[:, b]], axis=1)

    def contact_flags(self) -> np.ndarray:
        self._refresh()
        return self._read("sensordata")[:, self.layout.contact_sensor_adr] > 0

    def set_obstacle_poses(self, env_ids, poses) -> None:
        ids = world_ids(env_ids, self.num_envs)
        poses = obstacle_poses(poses, len(ids), len(self.scene.obstacles))
        mocap = self.layout.obstacle_mocap
        if mocap.size:
            self._mirror.edit(self.data.mocap_pos, lambda h: h.__setitem__(np.ix_(ids, mocap), poses[..., :3]))
            self._mirror.edit(self.data.mocap_quat, lambda h: h.__setitem__(np.ix_(ids, mocap), poses[..., 3:]))
        self._stale = True

    def obstacle_contact_flags(self) -> np.ndarray:
        if not self.scene.obstacles:
            return super().obstacle_contact_flags()
        self._refresh()
        return self._read("sensordata")[:, self.layout.obstacle_sensor_adr] > 0

    def _host_data(self, i: int) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """World i's model and data on the host, contacts and constraint forces as Warp computed them."""
        self._refresh()
        mm = self.host_world_model(i)
        md = mujoco.MjData(mm)
        mjw.get_data_into(md, mm, self.data, world_id=i)
        return mm, md

    def contacts(self, env_id: int) -> Contacts:
        i = int(world_ids(env_id, self.num_envs)[0])
        return hand_object_contacts(*self._host_data(i), self.layout)

    def self_contacts(self, env_id: int) -> tuple[SelfContact, ...]:
        i = int(world_ids(env_id, self.num_envs)[0])
        return robot_self_contacts(*self._host_data(i), self.layout)

    # ----------------------------------------------------------- objects
    def apply_object_velocity(self, env_ids, delta) -> None:
        ids = world_ids(env_ids, self.num_envs)
        delta = float_rows("apply_object_velocity(delta)", delta, len(ids), 6)
        pose, vel = self.object_state()
        L = self.layout
        jvel = to_joint_velocity(pose[ids, 3:], vel[ids] + delta)
        self._mirror.edit(self.data.qvel, lambda h: h.__setitem__((ids, slice(L.object_dof, L.object_dof + 6)), jvel))

    def set_object_pose(self, env_ids, pose) -> None:
        ids = world_ids(env_ids, self.num_envs)
        pose = object_poses("set_object_pose(pose)", pose, len(ids))
        L = self.layout
        self._mirror.edit(self.data.qpos, lambda h: h.__setitem__((ids, slice(L.object_qpos, L.object_qpos + 7)), pose))
        self._mirror.edit(self.data.qvel, lambda h: h.__setitem__((ids, slice(L.object_dof, L.object_dof + 6)), 0.0))
        self._stale = True

    def set_object(self, env_ids, object_index, scale=None) -> None:
        ids = world_ids(env_ids, self.num_envs)
        idx, sc = object_choice(object_index, scale, len(ids), len(self.scene.objects))
        variants = self._ensure_variants([(int(k), float(s)) for k, s in zip(idx, sc)])
        self._variant_of[ids] = variants
        for i, v in zip(ids, variants):
            self._mass[i], self._inertia[i] = self._variant_mass(int(v))
            self._friction[i] = self._variant_object(int(v)).friction
        self._write_world_params(ids)

    def set_object_mass(self, env_ids, mass) -> None:
        ids = world_ids(env_ids, self.num_envs)
        mass = object_masses(mass, len(ids))
        self._inertia[ids] *= (mass / self._mass[ids])[:, None]
        self._mass[ids] = mass
        b = self.layout.object_body
        self._mirror.edit(self.model.body_mass, lambda h: h.__setitem__((ids, b), mass))
        self._mirror.edit(self.model.body_inertia, lambda h: h.__setitem__((ids, b), self._inertia[ids]))
        with wp.ScopedDevice(self._device):
            mjw.set_const(self.model, self.data)

    def set_object_friction(self, env_ids, friction) -> None:
        ids = world_ids(env_ids, self.num_envs)
        friction = object_frictions(friction, len(ids))
        self._friction[ids] = friction
        g = self.layout.object_geoms
        self._mirror.edit(self.model.geom_friction,
                          lambda h: h.__setitem__((ids[:, None], g[None, :], 0), friction[:, None]))

    def object_mass(self) -> np.ndarray:
        return np.asarray(self._mirror.read(self.model.body_mass)[:, self.layout.object_body], dtype=np.float64)

    def object_friction(self) -> np.ndarray:
        return np.asarray(self._mirror.read(self.model.geom_friction)[:, self.layout.object_geom, 0], dtype=np.float64)

    def object_inertia(self) -> np.ndarray:
        return np.asarray(self._mirror.read(self.model.body_inertia)[:, self.layout.object_body], dtype=np.float64)

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        rng = self.host_model.jnt_range[self.layout.joint_ids]
        return rng[:, 0].copy(), rng[:, 1].copy()

    def object_assignment(self) -> tuple[np.ndarray, np.ndarray]:
        """(object index, scale) of every world, (num_envs,) each."""
        keys = np.array([self._variants[v] for v in self._variant_of])
        return keys[:, 0].astype(np.int64), keys[:, 1].astype(float)

    def raw_step_rate(self, nstep: int) -> float:
        """Plain `mujoco_warp.step` loop on one world holding world 0's model and state (on this backend's device)."""
        if nstep < 1:
            raise ValueError(f"raw_step_rate: nstep must be >= 1, got {nstep}")
        mm, md = self._host_data(0)
        with wp.ScopedDevice(self._device):
            m = mjw.put_model(mm)
            d = mjw.put_data(mm, md, nconmax=self.nconmax, njmax=self.njmax)
            mjw.step(m, d)          # kernels loaded before timing
            wp.synchronize()
            t0 = time.perf_counter()
            for _ in range(nstep):
                mjw.step(m, d)
            wp.synchronize()
        return nstep / (time.perf_counter() - t0)

    # ------------------------------------------------------ exact resume
    supports_state = True

    def get_state(self) -> dict[str, np.ndarray]:
        """Per-world object, mass, friction, gains, held command, faults and MuJoCo Warp's integration state."""
        idx, sc = self.object_assignment()
        state = {"object_index": idx, "object_scale": sc, "object_mass": self._mass.copy(),
                 "object_friction": self._friction.copy(), "kp": self._kp.copy(), "kd": self._kd.copy(),
                 "last_q_cmd": self._last_q_cmd.copy(), "last_qd_cmd": self._last_qd_cmd.copy(),
                 "fault": self._fault.copy()}
        state.update({f"data.{f}": self._mirror.read(getattr(self.data, f)).copy() for f in _STATE_FIELDS})
        return state

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        expected = {"object_index", "object_scale", "object_mass", "object_friction", "kp", "kd", "last_q_cmd",
                    "last_qd_cmd", "fault", *(f"data.{f}" for f in _STATE_FIELDS)}
        if set(state) != expected:
            raise ValueError(f"set_state: expected keys {sorted(expected)}, got {sorted(state)}")
        ids = np.arange(self.num_envs)
        self.set_object(ids, state["object_index"], state["object_scale"])
        self.set_object_mass(ids, state["object_mass"])
        self.set_object_friction(ids, state["object_friction"])
        self.set_gains(ids, state["kp"], state["kd"])
        self._last_q_cmd[:], self._last_qd_cmd[:] = state["last_q_cmd"], state["last_qd_cmd"]
        for f in _STATE_FIELDS:
            src = np.asarray(state[f"data.{f}"])
            dst = self._mirror.read(getattr(self.data, f))
            if src.shape != dst.shape:
                raise ValueError(f"set_state(data.{f}): expected shape {dst.shape}, got {src.shape}")
            self._mirror.edit(getattr(self.data, f), lambda h, src=src: h.__setitem__(Ellipsis, src))
        self._fault[:] = state["fault"]
        self._fault_reason = ["restored fault" if f else "" for f in self._fault]
        self._frozen = {}
        self._stale = True
        if self._fault.any():
            self._refresh()
            snap = {f: self._mirror.read(getattr(self.data, f)) for f in ("qpos", "qvel", "xpos", "xquat", "sensordata")}
            self._frozen = {int(i): {f: v[i].copy() for f, v in snap.items()} for i in np.flatnonzero(self._fault)}

    def close(self) -> None:
        self.model = self.data = None
