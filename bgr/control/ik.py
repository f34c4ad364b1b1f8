"""Damped least-squares IK (batched) and the arm's joint-command integration with limits.

numpy arrays or torch tensors in, the same kind out (bgr.arrays.namespace).
"""

from __future__ import annotations

import numpy as np

from bgr.arrays import asarray, namespace
from bgr.control._shapes import as_batch


def dls_ik(jacobian, twist, damping) -> np.ndarray:
    """qd = J^T (J J^T + lambda^2 I)^-1 twist, (N, n): least-squares joint velocity, damped near singularities.

    jacobian (N, 6, n) [linear; angular], twist (N, 6), damping lambda >= 0: scalar or (N,).
    """
    xp = namespace(jacobian, twist)
    J = asarray(jacobian, xp)
    tw = asarray(twist, xp, like=J)
    if J.ndim != 3:
        raise ValueError(f"dls_ik(jacobian): expected shape (N, m, n), got {tuple(J.shape)}")
    N, m, _ = J.shape
    if tuple(tw.shape) != (N, m):
        raise ValueError(f"dls_ik(twist): expected shape {(N, m)}, got {tuple(tw.shape)}")
    lam = asarray(damping, xp, like=J)
    if xp.any(lam < 0):
        raise ValueError("dls_ik(damping): must be >= 0")
    lam2 = xp.broadcast_to(xp.reshape(lam, (-1, 1, 1)) if lam.ndim else lam, (N, 1, 1)) ** 2
    Jt = xp.permute_dims(J, (0, 2, 1))
    A = xp.matmul(J, Jt) + lam2 * asarray(np.eye(m), xp, like=J)
    y = xp.linalg.solve(A, tw[:, :, None])
    return xp.matmul(Jt, y)[:, :, 0]


def clip_velocity(qd, qd_max) -> np.ndarray:
    """Scale each world's qd uniformly so that |qd_i| <= qd_max_i (keeps the direction of the twist).

    qd_max: scalar, (n,) per joint (numpy broadcasting, like joint limits) or (N, n).
    """
    qd = as_batch(qd, "clip_velocity(qd)")
    xp = namespace(qd)
    N, n = qd.shape
    try:
        lim = xp.broadcast_to(asarray(qd_max, xp, like=qd), (N, n))
    except (ValueError, RuntimeError):
        raise ValueError(f"clip_velocity(qd_max): shape {np.shape(qd_max)} does not broadcast to {(N, n)}") from None
    if xp.any(lim < 0):
        raise ValueError("clip_velocity(qd_max): must be >= 0")
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = xp.where(xp.abs(qd) > lim, lim / xp.abs(qd), 1.0)
    return qd * xp.min(ratio, axis=1, keepdims=True)


def arm_command_sequence(q_cmd0, qd, dt: float, nstep: int, lower, upper, qd_max) -> tuple[np.ndarray, np.ndarray]:
    """Arm joint commands for nstep physics steps, integrated from the previous arm command.

    qd (N, n) is scaled to respect qd_max (see clip_velocity), then q_{k+1} = clip(q_k + qd dt,
    lower, upper). Returns (q_cmd_seq, qd_cmd_seq), both (N, nstep, n); qd_cmd_seq is the realised
    rate (zero on a joint held at its limit). Limits: (n,) per joint or (N, n). A previous command
    outside the limits is first clipped into them.
    """
    q = as_batch(q_cmd0, "arm_command_sequence(q_cmd0)")
    xp = namespace(q)
    N, n = q.shape
    if not (dt > 0):
        raise ValueError(f"arm_command_sequence(dt): must be > 0, got {dt}")
    if int(nstep) != nstep or nstep < 1:
        raise ValueError(f"arm_command_sequence(nstep): must be a positive integer, got {nstep}")
    try:
        lo = xp.broadcast_to(asarray(lower, xp, like=q), (N, n))
        hi = xp.broadcast_to(asarray(upper, xp, like=q), (N, n))
    except (ValueError, RuntimeError):
        raise ValueError(f"arm_command_sequence: lower {np.shape(lower)} / upper {np.shape(upper)} "
                         f"do not broadcast to {(N, n)}") from None
    if xp.any(lo > hi):
        raise ValueError("arm_command_sequence: lower > upper for some joint")
    if tuple(qd.shape) != (N, n):
        raise ValueError(f"arm_command_sequence(qd): expected shape {(N, n)}, got {tuple(qd.shape)}")
    qd = clip_velocity(qd, qd_max)
    q = xp.clip(q, lo, hi)
    # Time-major rows (row 0: the clipped previous command) and maximum/minimum, which are clip's
    # arithmetic without its per-call overhead: the same numbers, at about half the cost.
    rows = [q]
    increment = qd * dt
    for _ in range(int(nstep)):
        rows.append(xp.minimum(xp.maximum(rows[-1] + increment, lo), hi))
    q_seq = xp.stack(rows)
    return xp.permute_dims(q_seq[1:], (1, 0, 2)), xp.permute_dims(xp.diff(q_seq, axis=0) / dt, (1, 0, 2))
