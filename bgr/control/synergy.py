"""Synergy prior of the hand action (paper Eq. 1): pull raw targets toward a PCA posture manifold.

q_tgt = (1 - beta) q + beta Pi(q),  Pi(q) = W^T W (q - q_bar) + q_bar,
with W (k, n) orthonormal rows (the retained PCA directions) and q_bar the mean posture.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

_ORTHO_TOL = 1e-5


@dataclass(frozen=True)
class SynergyBasis:
    """A posture manifold: mean (n,) and k orthonormal directions basis (k, n), validated on creation."""

    mean: np.ndarray
    basis: np.ndarray

    def __post_init__(self) -> None:
        mean = np.asarray(self.mean, dtype=float)
        basis = np.asarray(self.basis, dtype=float)
        if mean.ndim != 1:
            raise ValueError(f"SynergyBasis.mean: expected shape (n,), got {mean.shape}")
        if basis.ndim != 2 or basis.shape[1] != mean.shape[0]:
            raise ValueError(f"SynergyBasis.basis: expected shape (k, {mean.shape[0]}), got {basis.shape}")
        k, n = basis.shape
        if not 1 <= k <= n:
            raise ValueError(f"SynergyBasis.basis: need 1 <= k <= n = {n}, got k = {k}")
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(basis))):
            raise ValueError("SynergyBasis: mean and basis must be finite")
        gram_err = np.abs(basis @ basis.T - np.eye(k)).max()
        if gram_err > _ORTHO_TOL:
            raise ValueError(f"SynergyBasis.basis: rows must be orthonormal (max |W W^T - I| = {gram_err:.2e} "
                             f"> {_ORTHO_TOL})")
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "basis", basis)

    @property
    def dof(self) -> int:
        return self.mean.shape[0]

    @property
    def rank(self) -> int:
        return self.basis.shape[0]

    @classmethod
    def from_npz(cls, path: str | Path) -> "SynergyBasis":
        """Load from an .npz holding arrays `mean` (n,) and `basis` (k, n)."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"synergy file not found: {path}")
        try:
            data = np.load(path, allow_pickle=False)
        except Exception as exc:
            raise ValueError(f"{path}: not a readable .npz file ({exc})") from exc
        with data:
            missing = [k for k in ("mean", "basis") if k not in data.files]
            if missing:
                raise ValueError(f"{path}: missing array(s) {missing}; found {data.files}, "
                                 "expected 'mean' (n,) and 'basis' (k, n)")
            mean, basis = data["mean"], data["basis"]
        try:
            return cls(mean, basis)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc

    def save_npz(self, path: str | Path) -> None:
        """Write `mean` and `basis` to an .npz readable by from_npz."""
        np.savez(Path(path), mean=self.mean, basis=self.basis)

    def manifold_projection(self, q) -> np.ndarray:
        """Pi(q) = W^T W (q - q_bar) + q_bar for q (N, n)."""
        return (q - self.mean) @ self.basis.T @ self.basis + self.mean


def project(q_raw, basis: SynergyBasis | None, beta) -> np.ndarray:
    """Eq. 1: (1 - beta) q + beta Pi(q). basis None is the identity; beta in [0, 1], scalar or (N,)."""
    q = np.asarray(q_raw, dtype=float)
    if q.ndim != 2:
        raise ValueError(f"project(q_raw): expected shape (N, n), got {q.shape}")
    if basis is None:
        return q.copy()
    if q.shape[1] != basis.dof:
        raise ValueError(f"project(q_raw): {q.shape[1]} joints, synergy basis has {basis.dof}")
    b = np.asarray(beta, dtype=float)
    if np.any((b < 0) | (b > 1)):
        raise ValueError(f"project(beta): must be in [0, 1], got {beta}")
    if b.ndim == 1:
        if b.shape[0] != q.shape[0]:
            raise ValueError(f"project(beta): per-world beta needs length N={q.shape[0]}, got {b.shape[0]}")
        b = b[:, None]
    elif b.ndim > 1:
        raise ValueError(f"project(beta): expected a scalar or (N,), got shape {b.shape}")
    return (1.0 - b) * q + b * basis.manifold_projection(q)


def fit_pca(postures, k: int) -> SynergyBasis:
    """PCA of postures (M, n): mean and the k leading principal directions (orthonormal rows)."""
    X = np.asarray(postures, dtype=float)
    if X.ndim != 2:
        raise ValueError(f"fit_pca(postures): expected shape (M, n), got {X.shape}")
    M, n = X.shape
    if M < 2:
        raise ValueError(f"fit_pca(postures): need at least 2 postures, got {M}")
    if int(k) != k or not 1 <= k <= min(M - 1, n):
        raise ValueError(f"fit_pca(k): need an integer 1 <= k <= min(M - 1, n) = {min(M - 1, n)}, got {k}")
    if not np.all(np.isfinite(X)):
        raise ValueError("fit_pca(postures): contains non-finite values")
    mean = X.mean(axis=0)
    _, _, Vt = np.linalg.svd(X - mean, full_matrices=False)
    basis = Vt[: int(k)]
    # Deterministic sign: the largest-magnitude entry of each direction is positive.
    signs = np.sign(basis[np.arange(int(k)), np.argmax(np.abs(basis), axis=1)])
    return SynergyBasis(mean, basis * signs[:, None])
