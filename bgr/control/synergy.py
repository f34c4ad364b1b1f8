"""Synergy prior of the hand action (paper Eq. 1): pull raw targets toward a PCA posture manifold.

q_tgt = (1 - beta) q + beta Pi(q),  Pi(q) = W^T W (q - q_bar) + q_bar,
with W (k, n) orthonormal rows (the retained PCA directions) and q_bar the mean posture.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bgr.arrays import asarray, namespace
from bgr.io import atomic_write_bytes

_ORTHO_TOL = 1e-5
DEFAULT_VARIANCE = 0.9     # retained-variance fraction that picks k when k is not given


@dataclass(frozen=True)
class SynergyBasis:
    """A posture manifold: mean (n,) and k orthonormal directions basis (k, n), validated on creation.

    Optional fit statistics: `variances` (r,) the variance (rad^2) of the training postures along each of
    their r principal directions, descending (the first k are the retained ones), and `joints` (n,) the
    joint names the columns refer to.
    """

    mean: np.ndarray
    basis: np.ndarray
    variances: np.ndarray | None = None
    joints: tuple[str, ...] | None = None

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
        object.__setattr__(self, "_on_device", {})    # device -> (mean, basis) as tensors there
        if self.variances is not None:
            var = np.asarray(self.variances, dtype=float)
            if var.ndim != 1 or not k <= var.shape[0] <= n:
                raise ValueError(f"SynergyBasis.variances: expected shape (r,) with {k} <= r <= {n}, got {var.shape}")
            if not np.all(np.isfinite(var)) or np.any(var < 0) or np.any(np.diff(var) > 1e-12 * max(var[0], 1.0)):
                raise ValueError("SynergyBasis.variances: expected finite, non-negative values in descending order")
            if var.sum() <= 0:
                raise ValueError("SynergyBasis.variances: total variance must be > 0")
            object.__setattr__(self, "variances", var)
        if self.joints is not None:
            joints = tuple(str(j) for j in self.joints)
            if len(joints) != n:
                raise ValueError(f"SynergyBasis.joints: expected {n} names, got {len(joints)}")
            object.__setattr__(self, "joints", joints)

    @property
    def dof(self) -> int:
        return self.mean.shape[0]

    @property
    def rank(self) -> int:
        return self.basis.shape[0]

    @property
    def explained_variance_ratio(self) -> np.ndarray | None:
        """Fraction of the training postures' total variance along each principal direction (r,)."""
        return None if self.variances is None else self.variances / self.variances.sum()

    @property
    def retained_variance(self) -> float | None:
        """Fraction of the training postures' variance inside the k retained directions."""
        ratio = self.explained_variance_ratio
        return None if ratio is None else float(ratio[: self.rank].sum())

    @property
    def std(self) -> np.ndarray | None:
        """Standard deviation (rad) of the training postures along each retained direction (k,)."""
        return None if self.variances is None else np.sqrt(self.variances[: self.rank])

    @classmethod
    def from_npz(cls, path: str | Path) -> "SynergyBasis":
        """Load from an .npz holding `mean` (n,) and `basis` (k, n), optionally `variances` (r,), `joints` (n,)."""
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
            unknown = sorted(set(data.files) - {"mean", "basis", "variances", "joints"})
            if unknown:
                raise ValueError(f"{path}: unknown array(s) {unknown}; expected mean, basis, variances, joints")
            mean, basis = data["mean"], data["basis"]
            variances = data["variances"] if "variances" in data.files else None
            joints = tuple(data["joints"].tolist()) if "joints" in data.files else None
        try:
            return cls(mean, basis, variances, joints)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc

    def save_npz(self, path: str | Path) -> Path:
        """Write the basis (and its statistics, if any) atomically to an .npz readable by from_npz."""
        arrays = {"mean": self.mean, "basis": self.basis}
        if self.variances is not None:
            arrays["variances"] = self.variances
        if self.joints is not None:
            arrays["joints"] = np.array(self.joints, dtype=str)
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        return atomic_write_bytes(path, buf.getvalue())

    def manifold_projection(self, q) -> np.ndarray:
        """Pi(q) = W^T W (q - q_bar) + q_bar for q (N, n) (numpy, or a torch tensor: mean and basis copied
        to its device once)."""
        xp = namespace(q)
        if xp is np:
            return (q - self.mean) @ self.basis.T @ self.basis + self.mean
        if q.device not in self._on_device:
            self._on_device[q.device] = (asarray(self.mean, xp, like=q), asarray(self.basis, xp, like=q))
        mean, basis = self._on_device[q.device]
        return xp.matmul(xp.matmul(q - mean, xp.permute_dims(basis, (1, 0))), basis) + mean


def project(q_raw, basis: SynergyBasis | None, beta) -> np.ndarray:
    """Eq. 1: (1 - beta) q + beta Pi(q). basis None is the identity; beta in [0, 1], scalar or (N,)."""
    xp = namespace(q_raw)
    q = asarray(q_raw, xp)
    if q.ndim != 2:
        raise ValueError(f"project(q_raw): expected shape (N, n), got {tuple(q.shape)}")
    if basis is None:
        return xp.asarray(q, copy=True)
    if q.shape[1] != basis.dof:
        raise ValueError(f"project(q_raw): {q.shape[1]} joints, synergy basis has {basis.dof}")
    b = asarray(beta, xp, like=q)
    if xp.any((b < 0) | (b > 1)):
        raise ValueError(f"project(beta): must be in [0, 1], got {beta}")
    if b.ndim == 1:
        if b.shape[0] != q.shape[0]:
            raise ValueError(f"project(beta): per-world beta needs length N={q.shape[0]}, got {b.shape[0]}")
        b = b[:, None]
    elif b.ndim > 1:
        raise ValueError(f"project(beta): expected a scalar or (N,), got shape {tuple(b.shape)}")
    return (1.0 - b) * q + b * basis.manifold_projection(q)


def choose_rank(variances, fraction: float) -> int:
    """Smallest k whose k leading components hold at least `fraction` of the total variance."""
    var = np.asarray(variances, dtype=float)
    if var.ndim != 1 or var.size == 0 or np.any(var < 0) or var.sum() <= 0:
        raise ValueError(f"choose_rank(variances): expected a non-empty (r,) array of variances >= 0 with a "
                         f"positive sum, got {var}")
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"choose_rank(fraction): expected 0 < fraction <= 1, got {fraction}")
    cumulative = np.cumsum(var) / var.sum()
    # A relative tolerance so that fraction = 1 and exactly attained fractions pick the right k.
    return int(min(np.searchsorted(cumulative, fraction - 1e-12) + 1, var.size))


def fit_pca(postures, k: int | None = None, variance: float | None = None,
            joints: tuple[str, ...] | None = None) -> SynergyBasis:
    """PCA of postures (M, n): mean and the k leading principal directions (orthonormal rows).

    k given, or the smallest k retaining `variance` of the total (default DEFAULT_VARIANCE); not both.
    The result carries the variances along all min(M - 1, n) principal directions.
    """
    X = np.asarray(postures, dtype=float)
    if X.ndim != 2:
        raise ValueError(f"fit_pca(postures): expected shape (M, n), got {X.shape}")
    M, n = X.shape
    if M < 2:
        raise ValueError(f"fit_pca(postures): need at least 2 postures, got {M}")
    if k is not None and variance is not None:
        raise ValueError("fit_pca: give k or variance, not both")
    if k is not None and (int(k) != k or not 1 <= k <= min(M - 1, n)):
        raise ValueError(f"fit_pca(k): need an integer 1 <= k <= min(M - 1, n) = {min(M - 1, n)}, got {k}")
    if not np.all(np.isfinite(X)):
        raise ValueError("fit_pca(postures): contains non-finite values")
    mean = X.mean(axis=0)
    _, s, Vt = np.linalg.svd(X - mean, full_matrices=False)
    r = min(M - 1, n)
    variances = s[:r] ** 2 / (M - 1)
    if variances.sum() <= 0:
        raise ValueError("fit_pca(postures): all postures are identical (zero variance)")
    if k is None:
        k = choose_rank(variances, DEFAULT_VARIANCE if variance is None else variance)
    basis = Vt[: int(k)]
    # Deterministic sign: the largest-magnitude entry of each direction is positive.
    signs = np.sign(basis[np.arange(int(k)), np.argmax(np.abs(basis), axis=1)])
    return SynergyBasis(mean, basis * signs[:, None], variances, joints)


def synergy_state(basis: SynergyBasis | None) -> dict | None:
    """The synergy prior an action space was trained with, stored with the weights (the file may change later)."""
    return None if basis is None else {"mean": basis.mean, "basis": basis.basis}


def synergy_from_state(state: dict | None) -> SynergyBasis | None:
    """The SynergyBasis of a checkpoint's `synergy_state` entry (None: no Eq. 1 prior)."""
    return None if state is None else SynergyBasis(np.asarray(state["mean"]), np.asarray(state["basis"]))
