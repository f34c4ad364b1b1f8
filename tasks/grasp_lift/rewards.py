"""Reward terms of the grasp-and-lift task (the paper's Table I), pure functions over batches.

The reward of a step is the control period times the weighted sum of the terms (weights from
GraspLiftConfig), and 0 in a faulted world. numpy arrays or torch tensors in, the same kind out (bgr.arrays).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Mapping

import numpy as np

from bgr.arrays import asarray, namespace, vector_norm
from bgr.tasks.grasp_lift.frame import Frame

if TYPE_CHECKING:
    from bgr.tasks.grasp_lift.config import GraspLiftConfig


def coverage(contact_flags: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted count of hand links touching the object: sum_i w_i 1[l_i]. (N, L) -> (N,)."""
    xp = namespace(contact_flags)
    return xp.matmul(xp.astype(contact_flags, xp.float64), asarray(weights, xp, like=contact_flags))


def height(z: np.ndarray, z_rest: np.ndarray, z_max: float) -> np.ndarray:
    """Object lift above its settled height, clipped to [0, z_max] metres."""
    return namespace(z).clip(z - z_rest, 0.0, z_max)


def hold(object_pos: np.ndarray, goal: np.ndarray, tolerance: float) -> np.ndarray:
    """1 where the object is within `tolerance` metres of the goal, else 0. (N, 3) -> (N,)."""
    xp = namespace(object_pos)
    return xp.astype(vector_norm(object_pos - goal, xp) < tolerance, xp.float64)


def coverage_term(f: Frame, cfg: GraspLiftConfig) -> np.ndarray:
    return coverage(f.flags, f.contact_weights)


def height_term(f: Frame, cfg: GraspLiftConfig) -> np.ndarray:
    return height(f.object_pose[:, 2], f.z_rest, cfg.height_cap)


def hold_term(f: Frame, cfg: GraspLiftConfig) -> np.ndarray:
    return hold(f.object_pose[:, :3], f.goal, cfg.hold_tolerance)


TERMS = {"coverage": coverage_term, "height": height_term, "hold": hold_term}


def weights(cfg: GraspLiftConfig) -> dict[str, float]:
    """The weight of each term in TERMS (GraspLiftConfig's *_weight fields)."""
    return {"coverage": cfg.coverage_weight, "height": cfg.height_weight, "hold": cfg.hold_weight}


def total(terms: Mapping[str, np.ndarray], weights: Mapping[str, float], dt: float, faults: np.ndarray) -> np.ndarray:
    """dt * sum_k w_k r_k per world, summed in the order of `terms`; 0 where the world is faulted."""
    return namespace(faults).where(faults, 0.0, dt * sum(weights[k] * r for k, r in terms.items()))
