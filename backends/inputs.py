"""Checks of the arguments every backend takes (world ids, per-world rows, joint commands), in one place.

Each backend calls these before touching its engine, so bad input gets the same clear error on
every engine, naming the argument and what was expected.
"""

from __future__ import annotations

import numpy as np


def world_ids(env_ids, num_envs: int) -> np.ndarray:
    """Distinct world indices (k,) in [0, num_envs) from indices (a scalar or a sequence) or a boolean mask."""
    ids = np.asarray(env_ids)
    if ids.dtype == np.bool_:
        if ids.shape != (num_envs,):
            raise ValueError(f"env_ids: a boolean mask must have shape ({num_envs},), got {ids.shape}")
        ids = np.flatnonzero(ids)
    if ids.size and not np.issubdtype(ids.dtype, np.integer):
        raise TypeError(f"env_ids: expected integer world indices or a boolean mask, got dtype {ids.dtype}")
    ids = ids.astype(np.int64).reshape(-1)
    if ids.size and (ids.min() < 0 or ids.max() >= num_envs):
        raise IndexError(f"env_ids: expected indices in [0, {num_envs}), got {ids.tolist()}")
    if len(np.unique(ids)) != len(ids):
        raise ValueError(f"env_ids: indices must be unique (distinct worlds), got {ids.tolist()}")
    return ids


def float_rows(name: str, x, n: int, width: int | None = None) -> np.ndarray:
    """`x` as finite float64 rows of shape (n,) (width None) or (n, width)."""
    a = np.asarray(x, dtype=np.float64)
    shape = (n,) if width is None else (n, width)
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected finite values")
    return a


def object_poses(name: str, x, n: int, *, normalize: bool = True) -> np.ndarray:
    """(n, 7) finite object poses (position, wxyz quaternion) with non-zero quaternions, unit ones if `normalize`."""
    pose = float_rows(name, x, n, 7).copy()
    norm = np.linalg.norm(pose[:, 3:], axis=1)
    if np.any(norm < 1e-9):
        raise ValueError(f"{name}: quaternions (columns 3:7) must be non-zero")
    if normalize:
        pose[:, 3:] /= norm[:, None]
    return pose


def object_choice(object_index, scale, n: int, num_objects: int) -> tuple[np.ndarray, np.ndarray]:
    """`Backend.set_object`'s (n,) indices into the scene's objects and (n,) scales > 0 (ones when None)."""
    idx = np.asarray(object_index)
    if idx.size and not np.issubdtype(idx.dtype, np.integer):
        raise TypeError(f"set_object(object_index): expected integer indices, got dtype {idx.dtype}")
    idx = idx.astype(np.int64).reshape(-1)
    if idx.shape != (n,):
        raise ValueError(f"set_object(object_index): expected shape ({n},), got {idx.shape}")
    if idx.size and (idx.min() < 0 or idx.max() >= num_objects):
        raise IndexError(f"set_object(object_index): expected values in [0, {num_objects}), got {idx.tolist()}")
    scale = np.ones(n) if scale is None else float_rows("set_object(scale)", np.reshape(scale, -1), n)
    if np.any(scale <= 0):
        raise ValueError("set_object(scale): expected factors > 0")
    return idx, scale


def object_masses(mass, n: int) -> np.ndarray:
    """`Backend.set_object_mass`'s (n,) masses, finite and > 0 kg."""
    mass = float_rows("set_object_mass(mass)", np.reshape(mass, -1), n)
    if np.any(mass <= 0):
        raise ValueError("set_object_mass(mass): expected masses > 0 kg")
    return mass


def object_frictions(friction, n: int) -> np.ndarray:
    """`Backend.set_object_friction`'s (n,) sliding friction coefficients, finite and >= 0."""
    friction = float_rows("set_object_friction(friction)", np.reshape(friction, -1), n)
    if np.any(friction < 0):
        raise ValueError("set_object_friction(friction): expected coefficients >= 0")
    return friction


def servo_gains(kp, kd, n: int, nq: int) -> tuple[np.ndarray, np.ndarray]:
    """The (n, nq) servo gains of `Backend.set_gains`: finite and non-negative."""
    kp = float_rows("set_gains(kp)", kp, n, nq)
    kd = float_rows("set_gains(kd)", kd, n, nq)
    if np.any(kp < 0) or np.any(kd < 0):
        raise ValueError("set_gains: kp and kd must be >= 0")
    return kp, kd


def joint_commands(q_cmd, qd_cmd, num_envs: int, nq: int) -> tuple[np.ndarray, np.ndarray]:
    """The (num_envs, T, nq) position and velocity commands of `Backend.step`, T >= 1, finite."""
    q_cmd = np.asarray(q_cmd, dtype=np.float64)
    qd_cmd = np.asarray(qd_cmd, dtype=np.float64)
    if q_cmd.ndim != 3 or q_cmd.shape[0] != num_envs or q_cmd.shape[2] != nq:
        raise ValueError(f"step(q_cmd): expected shape ({num_envs}, T, {nq}), got {q_cmd.shape}")
    if qd_cmd.shape != q_cmd.shape:
        raise ValueError(f"step(qd_cmd): expected shape {q_cmd.shape} like q_cmd, got {qd_cmd.shape}")
    if q_cmd.shape[1] < 1:
        raise ValueError("step: T must be >= 1 (axis 1 of q_cmd: physics steps)")
    if not (np.all(np.isfinite(q_cmd)) and np.all(np.isfinite(qd_cmd))):
        raise ValueError("step: q_cmd and qd_cmd must be finite")
    return q_cmd, qd_cmd


def obstacle_poses(x, n: int, k: int) -> np.ndarray:
    """`Backend.set_obstacle_poses`' (n, K, 7) finite poses with unit quaternions (K: the scene's obstacles)."""
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (n, k, 7):
        raise ValueError(f"set_obstacle_poses(poses): expected shape ({n}, {k}, 7), got {a.shape}")
    return object_poses("set_obstacle_poses(poses)", a.reshape(n * k, 7), n * k).reshape(n, k, 7)


def reset_inputs(n: int, nq: int, q, object_pose, qd=None, object_velocity=None, normalize: bool = True):
    """`Backend.reset`'s arguments for n worlds, checked: q (n, nq), object pose (n, 7), qd (n, nq) and
    object velocity (n, 6), the velocities zero where not given."""
    q = float_rows("reset(q)", q, n, nq)
    pose = object_poses("reset(object_pose)", object_pose, n, normalize=normalize)
    qd = np.zeros((n, nq)) if qd is None else float_rows("reset(qd)", qd, n, nq)
    vel = np.zeros((n, 6)) if object_velocity is None else float_rows("reset(object_velocity)", object_velocity, n, 6)
    return q, pose, qd, vel
