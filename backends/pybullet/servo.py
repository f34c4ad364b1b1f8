"""Eq. 5 as joint torques for Bullet, with the velocity terms integrated implicitly as MuJoCo does.

Bullet integrates applied torques explicitly. With SI gains on light finger links (joint inertia
~1e-5 kg m^2, kd ~0.1 N m s/rad, dt = 4 ms: kd dt / I ~ 60) an explicit PD diverges in a few steps.
MuJoCo's `implicitfast` integrator treats velocity-proportional forces implicitly, solving
(M + dt D) qdd = f with D the forces' derivative with respect to qd. The same is done here, outside
Bullet, for the clipped law of Eq. 5: the torque is Eq. 5 evaluated at the end-of-step velocity qd+,

    tau = clip(kp (q_cmd - q) + kd (qd_cmd - qd+) + tau_g, -effort, effort) - d qd+
    M (qd+ - qd) / dt = tau - tau_g                    (gravity and its compensation cancel)

solved with an active set: the joints whose torque exceeds the effort most are fixed at the limit
(they pass on their clipped force and no damping), the others keep kd + d in the implicit matrix,
(M + dt diag(D)) qdd = rhs, until no free joint exceeds its limit (one solve when none saturates).
A light finger with a large error therefore moves at the implicit velocity instead of being kicked by
a full effort torque for a whole step, and a huge gain on one joint cannot leak into the others.
Without contacts Bullet then produces exactly qdd; Coriolis and contact forces stay explicit.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from bgr.control.pd import pd_torque


def implicit_acceleration(mass_matrix: np.ndarray, force: np.ndarray, diag: np.ndarray) -> np.ndarray:
    """Solve (M + diag(diag)) qdd = force for one world; M is symmetric positive definite."""
    n = mass_matrix.shape[0]
    a = mass_matrix.copy()
    a.flat[::n + 1] += diag                  # diag: (n,) or a scalar
    _, x, info = lapack.dposv(a, force, overwrite_a=1)
    if info != 0:    # not positive definite (should not happen for a valid robot): general solve
        x = np.linalg.solve(mass_matrix + np.diag(np.broadcast_to(diag, (n,))), force)
    return x


def servo_torque(q, qd, q_cmd, qd_cmd, kp, kd, damping, tau_g, effort, mass_matrix, dt: float) -> np.ndarray:
    """Joint torque (n,) to apply for one step of one world: Eq. 5 and passive damping at the implicit velocity."""
    static = kp * (q_cmd - q) + kd * qd_cmd + tau_g      # the velocity-independent part of Eq. 5
    qdd = implicit_acceleration(mass_matrix, static - kd * qd - tau_g - damping * qd, dt * (kd + damping))
    qd_next = qd + dt * qdd
    wanted = static - kd * qd_next
    if np.all(np.abs(wanted) <= effort):                 # the common case: no joint at its limit
        return pd_torque(q, qd_next, q_cmd, qd_cmd, kp, kd, tau_g, effort) - damping * qd_next
    n = len(q)
    effort = np.broadcast_to(np.asarray(effort, dtype=float), (n,))
    fixed = np.zeros(n, dtype=bool)
    tau_fixed = np.zeros(n)
    for _ in range(n):
        ratio = np.where(fixed, 0.0, np.abs(wanted) / np.maximum(effort, 1e-300))
        worst = ratio.max()
        if worst <= 1.0:
            break
        # Fix the worst offenders first: a joint that only exceeds its limit through its coupling to a
        # far worse one (a huge gain elsewhere) is left free and re-checked after the next solve.
        over = ratio >= max(1.0, 0.5 * worst)
        fixed |= over
        tau_fixed = np.where(over, np.clip(wanted, -effort, effort), tau_fixed)
        actuator = np.where(fixed, tau_fixed, static - kd * qd)
        free_kd = np.where(fixed, 0.0, kd)
        qdd = implicit_acceleration(mass_matrix, actuator - tau_g - damping * qd, dt * (free_kd + damping))
        qd_next = qd + dt * qdd
        wanted = static - kd * qd_next
    tau = np.where(fixed, tau_fixed, pd_torque(q, qd_next, q_cmd, qd_cmd, kp, kd, tau_g, effort))
    return tau - damping * qd_next
