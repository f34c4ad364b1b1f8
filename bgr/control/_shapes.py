"""Broadcasting of per-world / per-joint controller parameters against (N, n) arrays."""

from __future__ import annotations

import numpy as np

from bgr.arrays import asarray, namespace


def as_batch(x, name: str) -> np.ndarray:
    """A float (N, n) array (clear error otherwise), numpy or a torch tensor as given."""
    a = asarray(x, namespace(x))
    if a.ndim != 2:
        raise ValueError(f"{name}: expected shape (N, n), got {tuple(a.shape)}")
    return a


def per_world(x, N: int, n: int, name: str, like=None) -> np.ndarray:
    """Broadcast a parameter to (N, n).

    Accepted: a scalar; a 1-D array of length N (one value per world); an (N, n), (1, n) or
    (N, 1) array. A per-joint vector must be passed as (1, n) so that it cannot be confused with a
    per-world one when N == n. In the namespace and on the device of `like` (else of x).
    """
    xp = namespace(x, like)
    a = asarray(x, xp, like=like)
    if a.ndim == 1:
        if a.shape[0] != N:
            raise ValueError(f"{name}: a 1-D value is per world and needs length N={N}, got {a.shape[0]} "
                             f"(pass per-joint values as shape (1, {n}))")
        a = a[:, None]
    if a.ndim > 2:
        raise ValueError(f"{name}: expected a scalar, (N,), or (N, n) array, got shape {tuple(a.shape)}")
    try:
        return xp.broadcast_to(a, (N, n))
    except (ValueError, RuntimeError):     # (numpy's, torch's)
        raise ValueError(f"{name}: shape {tuple(a.shape)} does not broadcast to (N, n) = ({N}, {n})") from None
