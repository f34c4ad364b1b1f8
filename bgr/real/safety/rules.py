"""The safety rules as pure functions: each takes a command and its limits, returns the safe command and the hits.

A hit is (joint index, the value asked for, the limit it met). Rules never invent motion: they
only clip a command toward something already safe (the limits, the last safe command, the
measured position). `bgr.real.safety.layer.SafetyLayer` chains them, keeps their state and logs.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Hit(NamedTuple):
    joint: int
    value: float
    limit: float


def _hits(asked: np.ndarray, limit: np.ndarray, mask: np.ndarray) -> list[Hit]:
    return [Hit(int(i), float(asked[i]), float(limit[i])) for i in np.flatnonzero(mask)]


def non_finite(q: np.ndarray) -> list[Hit]:
    """Joints whose value is NaN or infinite (the whole command is then refused)."""
    bad = ~np.isfinite(q)
    return _hits(q, np.full(q.shape, np.nan), bad)


def clip_position(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, list[Hit]]:
    """Clip to [lower, upper]; a value exactly on a limit passes untouched."""
    out = np.clip(q, lower, upper)
    return out, _hits(q, np.where(q > upper, upper, lower), out != q)


def beyond_limits(q: np.ndarray, lower: np.ndarray, upper: np.ndarray, tolerance: float) -> list[Hit]:
    """Joints commanded more than `tolerance` past a limit (the whole command is then refused, not clipped)."""
    over = np.where(q > upper, q - upper, np.where(q < lower, lower - q, 0.0))
    return _hits(q, np.where(q > upper, upper, lower), over > tolerance)


def clip_velocity(qd: np.ndarray, v_max: np.ndarray) -> tuple[np.ndarray, list[Hit]]:
    """Clip a velocity feed-forward to [-v_max, v_max]."""
    out = np.clip(qd, -v_max, v_max)
    return out, _hits(qd, np.copysign(v_max, qd), out != qd)


def rate_limit(q: np.ndarray, q_last: np.ndarray, v_max: np.ndarray, period: float) -> tuple[np.ndarray, list[Hit]]:
    """Limit the step from the last safe command to v_max * period per joint (reported as a velocity)."""
    step = v_max * period
    out = np.clip(q, q_last - step, q_last + step)
    return out, _hits((q - q_last) / period, np.copysign(v_max, q - q_last), out != q)


def torque_limit(q: np.ndarray, q_meas: np.ndarray, effort: np.ndarray, kp: np.ndarray) -> tuple[np.ndarray, list[Hit]]:
    """Keep the servo's static torque kp |q - q_meas| within effort: q within effort/kp of the measured position.

    Joints with a non-finite measurement are left alone (their command is checked elsewhere).
    """
    reach = effort / kp
    known = np.isfinite(q_meas)
    lo = np.where(known, q_meas - reach, -np.inf)
    hi = np.where(known, q_meas + reach, np.inf)
    out = np.clip(q, lo, hi)
    with np.errstate(invalid="ignore"):
        tau = kp * (q - q_meas)
    return out, _hits(tau, np.copysign(effort, tau), out != q)
