"""Free-joint conventions of MuJoCo (shared by the MuJoCo and MuJoCo Warp backends): rotations, velocities.

A free joint's qvel is (v, w) with v in the world frame and w in the body frame; the Backend contract
reads and writes both in the world frame.
"""

from __future__ import annotations

import numpy as np


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """(..., 4) wxyz unit quaternions -> (..., 3, 3) rotation matrices."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def to_joint_velocity(quat: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """World-frame (v, w) (n, 6) -> free-joint qvel (v world, w in the body frame)."""
    rot = quat_to_mat(quat)
    return np.concatenate([vel[:, :3], np.einsum("nji,nj->ni", rot, vel[:, 3:])], axis=1)


def to_world_velocity(quat: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """Free-joint qvel (n, 6) (v world, w body) -> world-frame (v, w)."""
    rot = quat_to_mat(quat)
    return np.concatenate([qvel[:, :3], np.einsum("nij,nj->ni", rot, qvel[:, 3:])], axis=1)
