"""The raw PyBullet loop the backend is measured against: plain pybullet calls, the Eq. 5 servo inline.

An engine user driving one world with SI gains and MuJoCo's joint model would write exactly this
loop: read the joints, ask Bullet for the gravity and Coriolis torques and the mass matrix, take
the implicit step of the clipped PD with the armature on the diagonal (servo.py explains why), hand
the end-of-step velocity and its force bound to Bullet's joint motors and the gravity torque to
TORQUE_CONTROL, step. The world is built by the backend's own builder (same model, same engine
parameters), but no bgr code runs inside the timed loop.
"""

from __future__ import annotations

import time
from itertools import chain

import numpy as np
import pybullet as p
from scipy.linalg import lapack

from bgr.backends.pybullet.world import World


def raw_step_rate(world: World, q_hold: np.ndarray, kp: np.ndarray, kd: np.ndarray, effort: np.ndarray,
                  damping: np.ndarray, armature: np.ndarray, nstep: int) -> float:
    """Physics steps/s of `nstep` plain steps of `world` holding `q_hold` (spec order) with gains kp, kd.

    The servo is the backend's (servo.py) written out inline (gravity from inverse dynamics as is,
    which is exact for a level mount; a tilted one costs the backend two extra setGravity calls per
    step that this loop leaves out).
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
    d_d, arm_d = damping[spec_of_dof], armature[spec_of_dof]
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
        bias = np.asarray(p.calculateInverseDynamics(body, q_list, qd.tolist(), zero, physicsClientId=c)) - tau_g
        rows = p.calculateMassMatrix(body, q_list, physicsClientId=c)
        mass = np.fromiter(chain.from_iterable(rows), dtype=np.float64, count=n * n).reshape(n, n)
        mass.flat[::n + 1] += arm_d
        static = kp_d * (q_cmd - q) + tau_g
        passive = tau_g + bias + d_d * qd
        fixed = np.zeros(n, dtype=bool)
        act_fixed = np.zeros(n)
        for _ in range(n + 1):                     # the clipped implicit PD, active set as in servo.py
            a = mass.copy()
            a.flat[::n + 1] += dt * (np.where(fixed, 0.0, kd_d) + d_d)
            actuator = np.where(fixed, act_fixed, static - kd_d * qd)
            qd_next = qd + dt * lapack.dposv(a, actuator - passive, overwrite_a=1)[1]
            wanted = static - kd_d * qd_next
            ratio = np.where(fixed, 0.0, np.abs(wanted) / eff_d)
            if ratio.max() <= 1.0:
                break
            over = ratio >= max(1.0, 0.5 * ratio.max())
            fixed |= over
            act_fixed = np.where(over, np.clip(wanted, -eff_d, eff_d), act_fixed)
        act = np.where(fixed, act_fixed, np.clip(wanted, -eff_d, eff_d))
        bound = np.maximum(np.abs(np.clip(static, -eff_d, eff_d) - tau_g), np.abs(act - tau_g - d_d * qd_next))
        p.setJointMotorControlArray(body, joints, p.VELOCITY_CONTROL, targetVelocities=qd_next.tolist(),
                                    forces=bound.tolist(), physicsClientId=c)
        p.setJointMotorControlArray(body, joints, p.TORQUE_CONTROL, forces=tau_g.tolist(), physicsClientId=c)
        p.stepSimulation(physicsClientId=c)
    return nstep / (time.perf_counter() - t0)
