"""Eq. 5 as joint torques for Bullet, with the velocity terms integrated implicitly as MuJoCo does.

Bullet integrates applied torques explicitly. With SI gains on light finger links (joint inertia
~1e-5 kg m^2, kd ~0.1 N m s/rad, dt = 4 ms: kd dt / I ~ 60) an explicit PD diverges in a few steps.
MuJoCo's `implicitfast` integrator treats every velocity-proportional force implicitly: it solves
(M + dt D) qdd = f with D = kd + passive damping. The same is done here, outside Bullet:

    qdd* = (M + dt diag(kd + d))^-1 (kp (q_cmd - q) + kd (qd_cmd - qd) - d qd)
    qd+  = qd + dt qdd*                                    (end-of-step velocity)
    tau  = pd_torque(q, qd+, q_cmd, qd_cmd, kp, kd, tau_g, effort) - d qd+

so the PD of Eq. 5 (with its clip) and the passive damping are evaluated at the implicit velocity.
Without contacts and clipping Bullet then produces exactly qdd*; gravity is compensated by tau_g
and is left out of the prediction, as are Coriolis and contact forces (explicit, as in MuJoCo).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from bgr.control.pd import pd_torque


def implicit_acceleration(mass_matrix: np.ndarray, force: np.ndarray, diag: np.ndarray) -> np.ndarray:
    """Solve (M + diag(diag)) qdd = force for one world; M is symmetric positive definite."""
    n = len(diag)
    a = mass_matrix.copy()
    a.flat[::n + 1] += diag
    _, x, info = lapack.dposv(a, force, overwrite_a=1)
    if info != 0:    # not positive definite (should not happen for a valid robot): general solve
        x = np.linalg.solve(a, force)
    return x


def explicit_force(q, qd, q_cmd, qd_cmd, kp, kd, damping) -> np.ndarray:
    """The velocity-linear joint force of Eq. 5 plus passive damping at the current state (the rhs of the solve)."""
    return kp * (q_cmd - q) + kd * (qd_cmd - qd) - damping * qd


def servo_torque(q, qd, q_cmd, qd_cmd, kp, kd, damping, tau_g, effort, qdd, dt: float) -> np.ndarray:
    """Joint torque to apply for one step: clipped PD + gravity at the implicit velocity, minus passive damping."""
    qd_next = qd + dt * qdd
    return pd_torque(q, qd_next, q_cmd, qd_cmd, kp, kd, tau_g, effort) - damping * qd_next
