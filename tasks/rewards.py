"""Reward terms of the grasp-and-lift task (the paper's Table I), pure functions over batches."""

from __future__ import annotations

import numpy as np


def coverage(contact_flags: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted count of hand links touching the object: sum_i w_i 1[l_i]. (N, L) -> (N,)."""
    return contact_flags.astype(np.float64) @ np.asarray(weights, dtype=np.float64)


def height(z: np.ndarray, z_rest: np.ndarray, z_max: float) -> np.ndarray:
    """Object lift above its settled height, clipped to [0, z_max] metres."""
    return np.clip(z - z_rest, 0.0, z_max)


def hold(object_pos: np.ndarray, goal: np.ndarray, tolerance: float) -> np.ndarray:
    """1 where the object is within `tolerance` metres of the goal, else 0. (N, 3) -> (N,)."""
    return (np.linalg.norm(object_pos - goal, axis=-1) < tolerance).astype(np.float64)
