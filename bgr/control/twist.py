"""Palm pose error and the bounded desired twist that shrinks to zero at the target.

Same shape as the hand's velocity field (Eq. 4), applied to the palm: full speed far away,
linear slow-down within a distance, so the arm arrives without overshoot.
"""

from __future__ import annotations

import numpy as np

from bgr.arrays import asarray, namespace, vector_norm
from bgr.geometry import quat_conj, quat_mul, quat_to_rotvec


def _poses(x, name: str) -> np.ndarray:
    a = asarray(x, namespace(x))
    if a.ndim != 2 or a.shape[1] != 7:
        raise ValueError(f"{name}: expected poses of shape (N, 7) = (pos, wxyz quat), got {tuple(a.shape)}")
    return a


def pose_error(X_current, X_desired) -> np.ndarray:
    """(N, 6) error [p_des - p_cur; log(R_des R_cur^T)] in the world frame (shortest rotation)."""
    cur = _poses(X_current, "pose_error(X_current)")
    des = _poses(X_desired, "pose_error(X_desired)")
    if cur.shape != des.shape:
        raise ValueError(f"pose_error: X_current {cur.shape} and X_desired {des.shape} differ")
    rot = quat_to_rotvec(quat_mul(des[:, 3:], quat_conj(cur[:, 3:])))
    return namespace(cur, des).concat([des[:, :3] - cur[:, :3], rot], axis=1)


def _bounded(e: np.ndarray, vmax, slow, name: str) -> np.ndarray:
    xp = namespace(e)
    vmax = asarray(vmax, xp, like=e)
    slow = asarray(slow, xp, like=e)
    if vmax.ndim == 1:
        vmax = vmax[:, None]
    if slow.ndim == 1:
        slow = slow[:, None]
    if xp.any(vmax < 0):
        raise ValueError(f"bounded_twist({name} max): must be >= 0")
    if xp.any(slow <= 0):
        raise ValueError(f"bounded_twist({name} slowdown): must be > 0")
    norm = vector_norm(e, xp, keepdims=True)
    # |v| = vmax * min(|e| / slow, 1), along e.
    return vmax * e / xp.maximum(norm, slow)


def bounded_twist(error, max_linear, max_angular, linear_slowdown, angular_slowdown) -> np.ndarray:
    """Desired twist (N, 6) [v; w] along the error, |v| <= max_linear, |w| <= max_angular.

    |v| = max_linear * min(|e_p| / linear_slowdown, 1): full speed far away, linear shrink to zero
    within linear_slowdown (m); likewise for rotation (rad). Bounds scalar or (N,) per world.
    """
    xp = namespace(error)
    e = asarray(error, xp)
    if e.ndim != 2 or e.shape[1] != 6:
        raise ValueError(f"bounded_twist(error): expected shape (N, 6), got {tuple(e.shape)}")
    return xp.concat([_bounded(e[:, :3], max_linear, linear_slowdown, "linear"),
                           _bounded(e[:, 3:], max_angular, angular_slowdown, "angular")], axis=1)
