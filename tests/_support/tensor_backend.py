"""A backend that hands out torch tensors: any engine behind the Backend contract, its arrays moved to a device.

The env takes its tensor path for a backend whose arrays are torch tensors (bgr.arrays); with a CPU-only
engine this adaptor is how tests run that path next to the numpy one on the same physics.
"""

from __future__ import annotations

import numpy as np
import torch

from bgr.arrays import to_numpy
from bgr.backends.base import Backend


class TensorBackend(Backend):
    """Wraps `inner`: every array it returns becomes a tensor (same dtype) on `device`; inputs go back as numpy.

    `sent` records each step's (q_cmd, qd_cmd) as numpy (the commands the env gave the physics).
    """

    def __init__(self, inner: Backend, device: str | None = "cpu"):
        """device None: pass the inner backend's numpy arrays through (the numpy path, with `sent` recorded)."""
        self.inner, self.sent = inner, []
        self.device, self._tensors = (device, True) if device is not None else (inner.device, False)
        self.name = inner.name
        self.scene, self.num_envs, self.nq = inner.scene, inner.num_envs, inner.nq
        self.num_threads, self.seed = inner.num_threads, inner.seed
        self.joint_names, self.contact_link_names = inner.joint_names, inner.contact_link_names
        self.supports_state = inner.supports_state

    def _out(self, a):
        a = np.asarray(a)
        return torch.as_tensor(a.copy(), device=self.device) if self._tensors else a

    def reset(self, env_ids, q, object_pose, *args, **kwargs):
        return self.inner.reset(to_numpy(env_ids), to_numpy(q), to_numpy(object_pose), *args, **kwargs)

    def set_gains(self, env_ids, kp, kd):
        self.inner.set_gains(to_numpy(env_ids), to_numpy(kp), to_numpy(kd))

    def step(self, q_cmd, qd_cmd):
        q, qd = to_numpy(q_cmd), to_numpy(qd_cmd)
        self.sent.append((q.copy(), qd.copy()))
        self.inner.step(q, qd)

    def joint_state(self):
        return tuple(self._out(a) for a in self.inner.joint_state())

    def object_state(self):
        return tuple(self._out(a) for a in self.inner.object_state())

    def link_pose(self, link):
        return self._out(self.inner.link_pose(link))

    def contact_flags(self):
        return self._out(self.inner.contact_flags())

    def contacts(self, env_id):
        return self.inner.contacts(env_id)

    def faults(self):
        return self._out(self.inner.faults())

    def fault_reason(self, env_id):
        return self.inner.fault_reason(env_id)

    def apply_object_velocity(self, env_ids, delta):
        self.inner.apply_object_velocity(to_numpy(env_ids), to_numpy(delta))

    def set_object_pose(self, env_ids, pose):
        self.inner.set_object_pose(to_numpy(env_ids), to_numpy(pose))

    def set_object(self, env_ids, object_index, scale=None):
        self.inner.set_object(to_numpy(env_ids), to_numpy(object_index), None if scale is None else to_numpy(scale))

    def set_object_mass(self, env_ids, mass):
        self.inner.set_object_mass(to_numpy(env_ids), to_numpy(mass))

    def set_object_friction(self, env_ids, friction):
        self.inner.set_object_friction(to_numpy(env_ids), to_numpy(friction))

    def object_mass(self):
        return self.inner.object_mass()

    def object_friction(self):
        return self.inner.object_friction()

    def object_inertia(self):
        return self.inner.object_inertia()

    def joint_limits(self):
        return self.inner.joint_limits()

    def raw_step_rate(self, nstep):
        return self.inner.raw_step_rate(nstep)

    def get_state(self):
        return self.inner.get_state()

    def set_state(self, state):
        self.inner.set_state(state)

    def close(self):
        self.inner.close()
