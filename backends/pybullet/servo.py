"""Eq. 5 for Bullet: MuJoCo's implicit joint step (armature included) as a velocity target plus a force bound.

Bullet integrates applied torques explicitly and has no armature. MuJoCo, the reference, steps the
joints of the hand (link inertia ~1e-5 kg m^2, armature 2e-3) with `implicitfast`: the damping of the
PD and the passive damping are implicit, solved together with the contacts,

    (M + A + dt D) (qd+ - qd) / dt = act - tau_g - c(q, qd) - d qd + J^T lambda,
    act = clip(kp (q_cmd - q) + kd (qd_cmd - qd+) + tau_g, -effort, effort)   (D = kd + d on free joints)

with A = diag(armature) and c the Coriolis and centrifugal forces. A torque computed here, outside
Bullet's solver, cannot do both halves of that: evaluated at the free-motion velocity it cancels almost
all of the PD force whenever a contact stops the joint (a blocked finger pushed with 1/(1 + dt kd / I),
~1 %, of kp e; this was why the scripted grasp failed on PyBullet), and evaluated at the current
velocity it diverges on the light links (kd dt / I ~ 60).

So each joint gets a Bullet velocity motor, which Bullet's sequential-impulse solver solves together
with the contacts and joint limits:

- target velocity: qd+ of the equation above without contacts (`implicit_step`), i.e. the motion of
  MuJoCo's joint with its armature. Without contacts Bullet's joints follow it exactly, so free
  motion (step responses, tracking, coupling) is MuJoCo's, armature included;
- force bound: the actuator force (beyond gravity compensation) that joint would exert, at the target
  velocity or held still, whichever is larger (`force_bound`). A joint stopped by a contact therefore
  pushes with clip(kp e + kd qd_cmd + tau_g) - tau_g, up to the effort, as on MuJoCo; a joint pushed
  back by more than that yields;
- gravity compensation tau_g (inverse dynamics at zero velocity and acceleration) is applied as a
  torque, so gravity cancels exactly whatever the motor does.

What this does not reproduce: the armature's momentum in an impact (Bullet's link is light, so a
finger hitting an object transfers less impulse), and the compliance of the PD below its force bound
under a contact (the motor holds the target velocity rigidly until the bound is reached, where MuJoCo's
joint would give way by (force) / (M + A + dt D) per step). Statically, a held joint pushes with the PD
force of its lag, as on MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack


@dataclass(frozen=True)
class ServoCommand:
    """What one world's joints get for one physics step (Bullet DoF order)."""

    velocity: np.ndarray    # (n,) velocity-motor target: end-of-step velocity of the MuJoCo joint model
    max_force: np.ndarray   # (n,) velocity-motor force bound, >= 0
    torque: np.ndarray      # (n,) torque applied on top (gravity compensation)


def implicit_acceleration(mass_matrix: np.ndarray, force: np.ndarray, diag: np.ndarray) -> np.ndarray:
    """Solve (M + diag(diag)) qdd = force for one world; M is symmetric positive definite."""
    n = mass_matrix.shape[0]
    a = mass_matrix.copy()
    a.flat[::n + 1] += diag                  # diag: (n,) or a scalar
    _, x, info = lapack.dposv(a, force, overwrite_a=1)
    if info != 0:    # not positive definite (should not happen for a valid robot): general solve
        x = np.linalg.solve(mass_matrix + np.diag(np.broadcast_to(diag, (n,))), force)
    return x


def implicit_step(q, qd, q_cmd, qd_cmd, kp, kd, damping, tau_g, bias, effort, mass_matrix,
                  dt: float) -> tuple[np.ndarray, np.ndarray]:
    """End-of-step velocity qd+ (n,) and actuator force act (n,) of MuJoCo's implicit step without contacts.

    `mass_matrix` is the joint-space inertia the step integrates with (Bullet's M plus the armature),
    `bias` the Coriolis and centrifugal forces. The clip is handled with an active set: the joints whose
    force exceeds the effort most are fixed at the limit (they pass on their clipped force, with no
    velocity derivative), the others keep kd + d in the implicit matrix, until no free joint exceeds its
    limit (one solve when none saturates); a huge gain on one joint cannot leak into the others.
    """
    static = kp * (q_cmd - q) + kd * qd_cmd + tau_g      # the velocity-independent part of Eq. 5
    passive = tau_g + bias + damping * qd                # what the actuator works against, besides inertia
    qd_next = qd + dt * implicit_acceleration(mass_matrix, static - kd * qd - passive, dt * (kd + damping))
    wanted = static - kd * qd_next
    n = len(q)
    effort = np.broadcast_to(np.asarray(effort, dtype=float), (n,))
    if np.all(np.abs(wanted) <= effort):                 # the common case: no joint at its limit
        return qd_next, wanted
    fixed = np.zeros(n, dtype=bool)
    act_fixed = np.zeros(n)
    for _ in range(n):
        ratio = np.where(fixed, 0.0, np.abs(wanted) / np.maximum(effort, 1e-300))
        worst = ratio.max()
        if worst <= 1.0:
            break
        # Fix the worst offenders first: a joint that only exceeds its limit through its coupling to a
        # far worse one (a huge gain elsewhere) is left free and re-checked after the next solve.
        over = ratio >= max(1.0, 0.5 * worst)
        fixed |= over
        act_fixed = np.where(over, np.clip(wanted, -effort, effort), act_fixed)
        actuator = np.where(fixed, act_fixed, static - kd * qd)
        free_kd = np.where(fixed, 0.0, kd)
        qd_next = qd + dt * implicit_acceleration(mass_matrix, actuator - passive, dt * (free_kd + damping))
        wanted = static - kd * qd_next
    act = np.where(fixed, act_fixed, np.clip(wanted, -effort, effort))
    return qd_next, act


def force_bound(q, qd_next, act, q_cmd, qd_cmd, kp, kd, damping, tau_g, effort) -> np.ndarray:
    """Velocity-motor force bound (n,): the joint force beyond gravity compensation at qd+ or held still.

    At qd+ it is act - tau_g - d qd+ (what the actuator and passive damping apply in the free step);
    held still (qd+ = 0, a contact stopping the joint) it is clip(kp e + kd qd_cmd + tau_g) - tau_g.
    """
    held = np.clip(kp * (q_cmd - q) + kd * qd_cmd + tau_g, -effort, effort) - tau_g
    moving = act - tau_g - damping * qd_next
    return np.maximum(np.abs(held), np.abs(moving))


def servo_command(q, qd, q_cmd, qd_cmd, kp, kd, damping, armature, tau_g, bias, effort, mass_matrix,
                  dt: float) -> ServoCommand:
    """The Bullet command (n,) of one world for one step: Eq. 5 with MuJoCo's implicit, armature-loaded step.

    `mass_matrix` is Bullet's joint-space inertia at q (no armature); `armature` is added to its diagonal.
    """
    inertia = mass_matrix.copy()
    inertia.flat[::len(q) + 1] += armature
    qd_next, act = implicit_step(q, qd, q_cmd, qd_cmd, kp, kd, damping, tau_g, bias, effort, inertia, dt)
    bound = force_bound(q, qd_next, act, q_cmd, qd_cmd, kp, kd, damping, tau_g, effort)
    return ServoCommand(velocity=qd_next, max_force=bound, torque=np.asarray(tau_g, dtype=float))
