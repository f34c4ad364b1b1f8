"""Batched rigid-body pose utilities: wxyz quaternions, rotation matrices, 7-D poses, SO(3) log/exp.

Conventions used everywhere in bgr: quaternions are (w, x, y, z) and unit; a pose is
(x, y, z, qw, qx, qy, qz); every function accepts any leading batch shape (...). The per-step functions take numpy arrays or torch
tensors (bgr.arrays.namespace) and return the same kind, on the same device.
"""

from __future__ import annotations

import numpy as np

from bgr.arrays import asarray, namespace, vector_norm

_EPS = 1e-12


def _last(x, size: int, name: str) -> np.ndarray:
    """Float array whose last axis has `size` entries (clear error otherwise)."""
    a = asarray(x, namespace(x))
    if a.ndim == 0 or a.shape[-1] != size:
        raise ValueError(f"{name}: expected shape (..., {size}), got {a.shape}")
    return a


def _empty(like, shape: tuple):
    """Uninitialised float64 array of `shape` in the namespace and on the device of `like`."""
    xp = namespace(like)
    return np.empty(shape) if xp is np else xp.empty(shape, dtype=xp.float64, device=like.device)


def _zeros(like, shape: tuple):
    """Float64 zeros of `shape` in the namespace and on the device of `like`."""
    xp = namespace(like)
    return np.zeros(shape) if xp is np else xp.zeros(shape, dtype=xp.float64, device=like.device)


def _mat(x, name: str) -> np.ndarray:
    a = asarray(x, namespace(x))
    if a.ndim < 2 or a.shape[-2:] != (3, 3):
        raise ValueError(f"{name}: expected shape (..., 3, 3), got {a.shape}")
    return a


def quat_normalize(q) -> np.ndarray:
    """Unit quaternion with w >= 0 (the canonical one of the pair q, -q)."""
    q = _last(q, 4, "quat_normalize(q)")
    xp = namespace(q)
    norm = vector_norm(q, xp, keepdims=True)
    if xp.any(norm < _EPS):
        raise ValueError("quat_normalize(q): zero-norm quaternion")
    q = q / norm
    return xp.where(q[..., :1] < 0.0, -q, q)


def quat_conj(q) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion)."""
    q = _last(q, 4, "quat_conj(q)")
    return q * asarray([1.0, -1.0, -1.0, -1.0], namespace(q), like=q)


def quat_mul(a, b) -> np.ndarray:
    """Hamilton product a * b (apply b first, then a)."""
    a = _last(a, 4, "quat_mul(a)")
    b = _last(b, 4, "quat_mul(b)")
    xp = namespace(a, b)
    aw, ax, ay, az = xp.moveaxis(a, -1, 0)
    bw, bx, by, bz = xp.moveaxis(b, -1, 0)
    return xp.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


def quat_apply(q, v) -> np.ndarray:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    return namespace(q, v).einsum("...ij,...j->...i", quat_to_mat(q), _last(v, 3, "quat_apply(v)"))


def quat_to_mat(q) -> np.ndarray:
    """Rotation matrix (..., 3, 3) of a quaternion (normalised first)."""
    q = _last(q, 4, "quat_to_mat(q)")
    xp = namespace(q)
    norm = vector_norm(q, xp, keepdims=True)
    if xp.any(norm < _EPS):
        raise ValueError("quat_to_mat(q): zero-norm quaternion")
    w, x, y, z = xp.moveaxis(q / norm, -1, 0)
    R = _empty(q, tuple(q.shape[:-1]) + (3, 3))      # filled entry by entry: cheaper than nested stacks
    R[..., 0, 0], R[..., 0, 1], R[..., 0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    R[..., 1, 0], R[..., 1, 1], R[..., 1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    R[..., 2, 0], R[..., 2, 1], R[..., 2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return R


def mat_to_quat(R) -> np.ndarray:
    """Unit quaternion (w >= 0) of rotation matrices (..., 3, 3); Shepperd's method, stable near pi."""
    R = _mat(R, "mat_to_quat(R)")
    xp = namespace(R)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    trace = m00 + m11 + m22
    # Four candidate formulas; pick per element the one with the largest (well-conditioned) divisor.
    # Each difference/sum appears in two candidates: computed once, written into both.
    d21, d02, d10 = R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]
    s01, s02, s12 = R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1]
    cands = _empty(R, tuple(R.shape[:-2]) + (4, 4))                  # (..., 4 candidates, 4)
    cands[..., 0, 0], cands[..., 0, 1], cands[..., 0, 2], cands[..., 0, 3] = 1 + trace, d21, d02, d10
    cands[..., 1, 0], cands[..., 1, 1], cands[..., 1, 2], cands[..., 1, 3] = d21, 1 + m00 - m11 - m22, s01, s02
    cands[..., 2, 0], cands[..., 2, 1], cands[..., 2, 2], cands[..., 2, 3] = d02, s01, 1 - m00 + m11 - m22, s12
    cands[..., 3, 0], cands[..., 3, 1], cands[..., 3, 2], cands[..., 3, 3] = d10, s02, s12, 1 - m00 - m11 + m22
    pick = xp.argmax(xp.stack([trace, m00, m11, m22], axis=-1), axis=-1)
    q = xp.take_along_axis(cands, pick[..., None, None], axis=-2)[..., 0, :]
    return quat_normalize(q)


def pose_to_mat(pose) -> np.ndarray:
    """Homogeneous transform (..., 4, 4) of a pose (..., 7) = (pos, wxyz quat)."""
    pose = _last(pose, 7, "pose_to_mat(pose)")
    T = _zeros(pose, tuple(pose.shape[:-1]) + (4, 4))
    T[..., :3, :3] = quat_to_mat(pose[..., 3:])
    T[..., :3, 3] = pose[..., :3]
    T[..., 3, 3] = 1.0
    return T


def mat_to_pose(T) -> np.ndarray:
    """Pose (..., 7) of a homogeneous transform (..., 4, 4)."""
    xp = namespace(T)
    T = asarray(T, xp)
    if T.ndim < 2 or tuple(T.shape[-2:]) != (4, 4):
        raise ValueError(f"mat_to_pose(T): expected shape (..., 4, 4), got {tuple(T.shape)}")
    return xp.concat([T[..., :3, 3], mat_to_quat(T[..., :3, :3])], axis=-1)


def make_transform(pos=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4 transform from a position and a wxyz quaternion (unbatched convenience)."""
    return pose_to_mat(np.concatenate([_last(pos, 3, "pos"), _last(quat, 4, "quat")]))


def skew(v) -> np.ndarray:
    """Cross-product matrix [v]_x (..., 3, 3)."""
    v = _last(v, 3, "skew(v)")
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1),
                     np.stack([-y, x, z], -1)], axis=-2)


def rotvec_to_quat(v) -> np.ndarray:
    """Unit quaternion of a rotation vector (axis * angle)."""
    v = _last(v, 3, "rotvec_to_quat(v)")
    xp = namespace(v)
    angle = vector_norm(v, xp, keepdims=True)
    half = 0.5 * angle
    # sin(angle/2)/angle, with its Taylor series near zero.
    small = angle < 1e-6
    scale = xp.where(small, 0.5 - angle ** 2 / 48.0, xp.sin(half) / xp.where(small, 1.0, angle))
    return xp.concat([xp.cos(half), v * scale], axis=-1)


def quat_to_rotvec(q) -> np.ndarray:
    """Rotation vector (angle in [0, pi]) of a quaternion; the shortest rotation of the pair q, -q."""
    q = quat_normalize(q)
    xp = namespace(q)
    vec = q[..., 1:]
    s = vector_norm(vec, xp, keepdims=True)
    angle = 2.0 * xp.atan2(s, q[..., :1])
    small = s < 1e-9
    # angle / s -> 2 / w as s -> 0.
    scale = xp.where(small, 2.0 / q[..., :1], angle / xp.where(small, 1.0, s))
    return vec * scale


def rotvec_exp(v) -> np.ndarray:
    """SO(3) exponential: rotation matrix (..., 3, 3) of a rotation vector (..., 3)."""
    return quat_to_mat(rotvec_to_quat(v))


def rotvec_log(R) -> np.ndarray:
    """SO(3) logarithm: rotation vector (..., 3), angle in [0, pi], of rotation matrices (..., 3, 3)."""
    return quat_to_rotvec(mat_to_quat(R))


def rpy_to_mat(rpy) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    rpy = _last(rpy, 3, "rpy_to_mat(rpy)")
    cr, cp, cy = np.cos(rpy[..., 0]), np.cos(rpy[..., 1]), np.cos(rpy[..., 2])
    sr, sp, sy = np.sin(rpy[..., 0]), np.sin(rpy[..., 1]), np.sin(rpy[..., 2])
    return np.stack([
        np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1),
        np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1),
        np.stack([-sp, cp * sr, cp * cr], -1),
    ], axis=-2)
