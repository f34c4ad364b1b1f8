"""Hand module output stage: raw policy action -> joint targets (Eq. 1) and grasp score.

The policy emits n raw joint values in [-1, 1] plus one raw score. Targets are mapped onto the
joint ranges, pulled toward the synergy manifold, clipped to the limits, and replaced by the
splayed pre-grasp posture wherever the arm has not engaged the hand (g_t = 0).
numpy arrays or torch tensors in, the same kind out (bgr.arrays.namespace).
"""

from __future__ import annotations

import numpy as np

from bgr.arrays import asarray, namespace
from bgr.control.synergy import SynergyBasis, project


def _joint_vector(x, N: int, n: int, name: str, like) -> np.ndarray:
    xp = namespace(like)
    a = asarray(x, xp, like=like)
    if tuple(a.shape) not in ((n,), (N, n), (1, n)):
        raise ValueError(f"hand_targets({name}): expected shape ({n},) or ({N}, {n}), got {tuple(a.shape)}")
    return xp.broadcast_to(a, (N, n))


def action_to_joint_range(raw, lower, upper) -> np.ndarray:
    """Affine map of raw actions (clipped to [-1, 1]) onto [lower, upper]: -1 -> lower, +1 -> upper."""
    xp = namespace(raw)
    a = xp.clip(asarray(raw, xp), -1.0, 1.0)
    return lower + 0.5 * (a + 1.0) * (upper - lower)


def hand_targets(raw_action, engage, lower, upper, pregrasp, synergy: SynergyBasis | None, beta) -> np.ndarray:
    """q_tgt (N, n): joint-range map, Eq. 1 projection, clip to [lower, upper]; pregrasp where not engaged.

    raw_action (N, n), nominally in [-1, 1] (values outside are clipped, as for any bounded action
    space); engage (N,) bool g_t; lower/upper/pregrasp (n,) or (N, n); beta scalar or (N,).
    """
    xp = namespace(raw_action)
    raw = asarray(raw_action, xp)
    if raw.ndim != 2:
        raise ValueError(f"hand_targets(raw_action): expected shape (N, n), got {tuple(raw.shape)}")
    N, n = raw.shape
    g = np.asarray(engage) if xp is np else xp.asarray(engage, device=raw.device)
    if tuple(g.shape) != (N,):
        raise ValueError(f"hand_targets(engage): expected shape ({N},), got {tuple(g.shape)}")
    if g.dtype != xp.bool:
        if not xp.all((g == 0) | (g == 1)):
            raise ValueError("hand_targets(engage): expected booleans (or 0/1)")
        g = xp.astype(g, xp.bool)
    lo = _joint_vector(lower, N, n, "lower", raw)
    hi = _joint_vector(upper, N, n, "upper", raw)
    pre = _joint_vector(pregrasp, N, n, "pregrasp", raw)
    if xp.any(lo > hi):
        raise ValueError("hand_targets: lower > upper for some joint")
    q = project(action_to_joint_range(raw, lo, hi), synergy, beta)
    q = xp.clip(q, lo, hi)
    return xp.where(g[:, None], q, pre)


def score_from_action(raw) -> np.ndarray:
    """Grasp score gamma in [0, 1] from the raw score action: gamma = clip((a + 1) / 2, 0, 1).

    The same affine [-1, 1] -> [0, 1] map as the joint targets, so the policy's action space is one
    box; a = -1 means "not ready", a = +1 "grasp stable, lift".
    """
    xp = namespace(raw)
    return xp.clip(0.5 * (asarray(raw, xp) + 1.0), 0.0, 1.0)


def split_action(action, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Split a policy action (N, n + 1) into raw joint targets (N, n) and raw score (N,): score LAST."""
    a = asarray(action, namespace(action))
    if a.ndim != 2 or a.shape[1] != n + 1:
        raise ValueError(f"split_action: expected shape (N, {n + 1}) = n joint targets + 1 score, "
                         f"got {tuple(a.shape)}")
    return a[:, :n], a[:, n]
