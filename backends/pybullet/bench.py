"""The raw PyBullet loop the backend is measured against: plain pybullet calls, the Eq. 5 torque inline.

An engine user driving one world with SI gains would write exactly this loop: read the joints,
ask Bullet for the gravity torque and the mass matrix, compute the clipped PD torque with implicit
damping (see servo.py for why), apply it, step. The world is
built by the backend's own builder (same model), but no bgr code runs inside the timed loop.
"""

from __future__ import annotations

import time
from itertools import chain

import numpy as np
import pybullet as p
from scipy.linalg import lapack

from bgr.backends.pybullet.world import World


def raw_step_rate(world: World, q_hold: np.ndarray, kp: np.ndarray, kd: np.ndarray, effort: np.ndarray,
                  damping: np.ndarray, nstep: int) -> float:
    """Physics steps/s of `nstep` plain steps of `world` holding `q_hold` (spec order) with gains kp, kd.

    The torque is the backend's (servo.py) written out inline: Eq. 5 + gravity at the implicit velocity
    (gravity from inverse dynamics as is, which is exact for a level mount; a tilted one costs the
    backend two extra setGravity calls per step that this loop leaves out).
    """
    if nstep < 1:
        raise ValueError(f"raw_step_rate: nstep must be >= 1, got {nstep}")
    c, body = world.client, world.robot
    if body < 0:            # no robot: the loop is stepSimulation alone
        t0 = time.perf_counter()
        for _ in range(nstep):
            p.stepSimulation(physicsClientId=c)
        return nstep / (time.perf_counter() - t0)
    # Everything in Bullet's DoF order (movable joints by index), as a PyBullet user would keep it.
    spec_of_dof = world.layout.dof_order
    joints = [int(world.layout.joints[k]) for k in spec_of_dof]
    kp_d, kd_d, eff_d, q_cmd = kp[spec_of_dof], kd[spec_of_dof], effort[spec_of_dof], q_hold[spec_of_dof]
    d_d = damping[spec_of_dof]
    n = len(joints)
    dt = world.scene.physics.dt
    zero = [0.0] * n
    t0 = time.perf_counter()
    for _ in range(nstep):
        states = p.getJointStates(body, joints, physicsClientId=c)
        q = np.array([s[0] for s in states])
        qd = np.array([s[1] for s in states])
        q_list = q.tolist()
        tau_g = np.asarray(p.calculateInverseDynamics(body, q_list, zero, zero, physicsClientId=c))
        rows = p.calculateMassMatrix(body, q_list, physicsClientId=c)
        mass = np.fromiter(chain.from_iterable(rows), dtype=np.float64, count=n * n).reshape(n, n)
        static = kp_d * (q_cmd - q) + tau_g
        fixed = np.zeros(n, dtype=bool)
        tau_fixed = np.zeros(n)
        for _ in range(n + 1):                     # the clipped implicit PD, active set as in servo.py
            a = mass.copy()
            a.flat[::n + 1] += dt * (np.where(fixed, 0.0, kd_d) + d_d)
            actuator = np.where(fixed, tau_fixed, static - kd_d * qd)
            qd_next = qd + dt * lapack.dposv(a, actuator - tau_g - d_d * qd, overwrite_a=1)[1]
            wanted = static - kd_d * qd_next
            ratio = np.where(fixed, 0.0, np.abs(wanted) / eff_d)
            if ratio.max() <= 1.0:
                break
            over = ratio >= max(1.0, 0.5 * ratio.max())
            fixed |= over
            tau_fixed = np.where(over, np.clip(wanted, -eff_d, eff_d), tau_fixed)
        tau = np.where(fixed, tau_fixed, np.clip(wanted, -eff_d, eff_d)) - d_d * qd_next
        p.setJointMotorControlArray(body, joints, p.TORQUE_CONTROL, forces=tau.tolist(), physicsClientId=c)
        p.stepSimulation(physicsClientId=c)
    return nstep / (time.perf_counter() - t0)
