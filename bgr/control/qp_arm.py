"""QP arm controller (OSQP): palm twist -> joint velocities under joint, velocity and collision constraints.

The deployment alternative to damped least-squares IK (bgr.control.ik.dls_ik). Each control step,
per world:

    min_qd  ||J qd - twist||^2_W + w_post ||qd - k_post (q_home - q)||^2 + damping ||qd||^2
    s.t.    max(-qd_max, (lower + m - q) / h) <= qd <= min(qd_max, (upper - m - q) / h)   (never forcing motion)
            n_i^T J_i qd h >= -gain (d_i - d_min)      for every link-obstacle pair closer than d_detect
                                                       (at its closest point and at both segment ends)

with h the time qd is held (one policy step). Matrices have a fixed sparsity pattern built once and
are updated in place; OSQP warm-starts from the previous step. A world whose QP is infeasible, not
converged or whose solution misses a constraint by more than `check_tol` gets zero velocity and a
status saying why.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Sequence

import time

import numpy as np
import osqp
import scipy.sparse as sp

from bgr.control.collision import LinkCapsule, Obstacle, Plane, capsule_segments
from bgr.fields import require_non_negative, require_positive
from bgr.kinematics import SerialChain

_INF = 1e30


class QPStatus(IntEnum):
    """Outcome of one world's QP; anything but OK means the returned velocity is zero."""

    OK = 0
    INFEASIBLE = 1          # the constraints admit no velocity (OSQP primal infeasible)
    NOT_CONVERGED = 2       # max iterations, inaccurate solution, or a constraint missed by > check_tol
    INVALID_INPUT = 3       # non-finite q, Jacobian or twist


@dataclass(frozen=True)
class QPArmConfig:
    """Weights (twist rows: m/s and rad/s), limits and solver settings of the QP arm (SI units).

    damping 0.0025 = the DLS lambda 0.05 squared, so with posture_weight 0 and no active constraint the
    QP's answer is dls_ik's. limit_margin (rad) keeps the joints off their limits; min_distance,
    detection_distance (m) and damper_gain (0 < gain <= 1) shape the collision velocity damper.
    eps_abs / eps_rel: OSQP tolerances. OSQP's answer may miss a bound by its primal residual (about
    eps_abs + eps_rel |A qd|), so the QP is posed with every bound tightened by twice that and the
    answer checked against the true bounds: check_tol is the largest accepted violation (joint rows
    rad/s, collision rows m over the horizon). Tighter eps (1e-7) stalls ADMM on the dual residual
    (4000 iterations) when a link rests on an obstacle. polish: OSQP's active-set refinement of the
    ADMM answer (exact on the active constraints). When the unconstrained optimum satisfies every bound
    it is the answer and OSQP is not called: free motion costs one n x n solve, and OSQP 1.x, which
    prints "Polishing not needed" on every solve without an active constraint whatever `verbose`
    (osqp/osqp#785), stays quiet.
    """

    linear_weight: float = 1.0
    angular_weight: float = 1.0
    damping: float = 0.0025
    posture_weight: float = 1e-3
    posture_gain: float = 1.0
    limit_margin: float = 0.01
    min_distance: float = 0.01
    detection_distance: float = 0.1
    damper_gain: float = 0.5
    eps_abs: float = 1e-5
    eps_rel: float = 1e-5
    max_iter: int = 4000
    check_tol: float = 1e-6
    polish: bool = True

    def __post_init__(self) -> None:
        require_non_negative(self, "linear_weight", "angular_weight", "damping", "posture_weight", "posture_gain",
                             "limit_margin", "min_distance")
        require_positive(self, "eps_abs", "eps_rel", "check_tol")
        if not self.detection_distance > self.min_distance:
            raise ValueError(f"QPArmConfig: detection_distance {self.detection_distance} must exceed "
                             f"min_distance {self.min_distance}")
        if not 0 < self.damper_gain <= 1:
            raise ValueError(f"QPArmConfig.damper_gain: must be in (0, 1], got {self.damper_gain}")
        if self.linear_weight + self.angular_weight + self.damping + self.posture_weight <= 0:
            raise ValueError("QPArmConfig: the objective needs a positive weight")


def _per_joint(x, n: int, name: str) -> np.ndarray:
    if np.ndim(x) != 0 and np.shape(x) != (n,):
        raise ValueError(f"{name}: expected a scalar or shape ({n},), got {np.shape(x)}")
    return np.broadcast_to(np.asarray(x, dtype=float), (n,)).copy()


def _pairs(capsules: Sequence[LinkCapsule], obstacles: Sequence[Obstacle]) -> list[tuple[int, np.ndarray]]:
    """For each obstacle, the capsules it is checked against (planes skip capsules on chain joint 0)."""
    all_c = np.arange(len(capsules))
    return [(k, all_c[[c.joint > 0 for c in capsules]] if isinstance(o, Plane) else all_c)
            for k, o in enumerate(obstacles)]


def _free_optimum(P: np.ndarray, c: np.ndarray, G: np.ndarray, l: np.ndarray, u: np.ndarray) -> np.ndarray | None:
    """The unconstrained minimiser -P^-1 c if it satisfies l <= [I; G] x <= u (then it solves the QP), else None."""
    try:
        x = np.linalg.solve(P, -c)
    except np.linalg.LinAlgError:
        return None
    Ax = np.r_[x, G @ x]
    return x if np.all(Ax >= l) and np.all(Ax <= u) else None


class QPArmController:
    """Joint velocities of N worlds tracking palm twists, one warm-started OSQP problem per world.

    chain: the palm chain (its frames carry the capsules); lower/upper/qd_max (n,); horizon h (s): how
    long qd is held; home (n,): posture target; capsules and obstacles fix the constraint rows
    (`set_obstacles` may move obstacles, not add any).
    """

    def __init__(self, chain: SerialChain, num_envs: int, lower, upper, qd_max, horizon: float, home=None,
                 capsules: Sequence[LinkCapsule] = (), obstacles: Sequence[Obstacle] = (),
                 config: QPArmConfig = QPArmConfig()):
        n = chain.dof
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"QPArmController(num_envs): expected a positive integer, got {num_envs}")
        if not horizon > 0:
            raise ValueError(f"QPArmController(horizon): must be > 0, got {horizon}")
        vec = lambda x, name: _per_joint(x, n, f"QPArmController({name})")
        self.chain, self.num_envs, self.n, self.h, self.config = chain, int(num_envs), n, float(horizon), config
        self.lower, self.upper, self.qd_max = vec(lower, "lower"), vec(upper, "upper"), vec(qd_max, "qd_max")
        if np.any(self.qd_max <= 0) or np.any(self.lower > self.upper):
            raise ValueError("QPArmController: need qd_max > 0 and lower <= upper")
        self.home = None if home is None else vec(home, "home")
        self.capsules = tuple(capsules)
        self.obstacles = tuple(obstacles)
        self._pairs = _pairs(self.capsules, self.obstacles)
        self.n_rows = 3 * sum(len(c) for _, c in self._pairs)   # per pair: witness point and both ends
        self.W = np.repeat([config.linear_weight, config.angular_weight], 3)
        self._triu = np.triu_indices(n)
        order = np.lexsort((self._triu[0], self._triu[1]))          # CSC order: by column, then row
        self._triu = (self._triu[0][order], self._triu[1][order])
        self._solvers = [self._setup() for _ in range(self.num_envs)]
        self.status = np.zeros(self.num_envs, dtype=int)
        self.last_distance = np.full((self.num_envs, self.n_rows), np.inf)   # signed distances (m) of the pairs
        self.osqp_time = np.zeros(self.num_envs)     # s of OSQP update + solve in the last step (0: not called)

    def _setup(self) -> osqp.OSQP:
        """One OSQP problem with the fixed pattern: P upper triangle dense, A = [I; every pair row dense]."""
        n, m = self.n, self.n_rows
        rows, cols = self._triu
        P = sp.csc_matrix((np.where(rows == cols, 1.0, 0.0), rows, np.r_[0, np.cumsum(np.arange(1, n + 1))]),
                          shape=(n, n))
        A_idx = np.concatenate([np.r_[j, np.arange(n, n + m)] for j in range(n)])
        A = sp.csc_matrix((np.ones(n * (1 + m)), A_idx, np.arange(0, n * (1 + m) + 1, 1 + m)), shape=(n + m, n))
        prob = osqp.OSQP()
        cfg = self.config
        prob.setup(P, np.zeros(n), A, -np.ones(n + m), np.ones(n + m), eps_abs=cfg.eps_abs, eps_rel=cfg.eps_rel,
                   max_iter=cfg.max_iter, polishing=cfg.polish, warm_starting=True, verbose=False)
        return prob

    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> None:
        """Move the obstacles (same kinds, same order as at construction; positions may be per world)."""
        obstacles = tuple(obstacles)
        if [type(o) for o in obstacles] != [type(o) for o in self.obstacles]:
            raise ValueError(f"QPArmController.set_obstacles: expected obstacles of kinds "
                             f"{[type(o).__name__ for o in self.obstacles]}, got {[type(o).__name__ for o in obstacles]}")
        self.obstacles = obstacles

    def collision_rows(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distances (N, R) of every link-obstacle pair and their rows n^T J_p (N, R, n)."""
        N, R = q.shape[0], self.n_rows
        if R == 0:
            return np.zeros((N, 0)), np.zeros((N, 0, self.n))
        frames, axes_w, origins_w = self.chain.link_frames(q)
        p0, p1 = capsule_segments(self.capsules, frames)
        radius = np.array([c.radius for c in self.capsules])
        joint = np.array([c.joint for c in self.capsules])
        d, normals, points, links = [], [], [], []
        for k, idx in self._pairs:
            obstacle, a, b, r = self.obstacles[k], p0[:, idx], p1[:, idx], radius[idx]
            # The closest point alone misses a segment that tilts into a face it lies parallel to:
            # its two ends get rows too.
            rows = [obstacle.distance(a, b, r)] + [(*obstacle.point_distance(e), e) for e in (a, b)]
            for i, (dk, nk, sk) in enumerate(rows):
                d.append(np.broadcast_to(dk - (r if i else 0.0), (N, len(idx))))
                normals.append(np.broadcast_to(nk, (N, len(idx), 3)))
                points.append(np.broadcast_to(sk, (N, len(idx), 3)))
                links.append(joint[idx])
        Jp = self.chain.point_jacobian(axes_w, origins_w, np.concatenate(links), np.concatenate(points, axis=1))
        return np.concatenate(d, axis=1), np.einsum("nri,nrij->nrj", np.concatenate(normals, axis=1), Jp)

    def solve(self, q, jacobian, twist) -> tuple[np.ndarray, np.ndarray]:
        """Joint velocities (N, n) and QPStatus codes (N,) for arm q (N, n), palm Jacobian (N, 6, n), twist (N, 6)."""
        q, J, tw = (np.asarray(x, dtype=float) for x in (q, jacobian, twist))
        N, n, cfg, h = self.num_envs, self.n, self.config, self.h
        if q.shape != (N, n) or J.shape != (N, 6, n) or tw.shape != (N, 6):
            raise ValueError(f"QPArmController.solve: expected q {(N, n)}, jacobian {(N, 6, n)}, twist {(N, 6)}; "
                             f"got {q.shape}, {J.shape}, {tw.shape}")
        qd = np.zeros((N, n))
        status = np.full(N, int(QPStatus.OK))
        valid = np.isfinite(q).all(1) & np.isfinite(J).all((1, 2)) & np.isfinite(tw).all(1)
        status[~valid] = QPStatus.INVALID_INPUT
        q_safe = np.where(valid[:, None], q, np.clip(0.0, self.lower, self.upper))   # invalid worlds: any finite q
        d, G = self.collision_rows(q_safe)
        self.last_distance = d
        JW = J.transpose(0, 2, 1) * self.W[None, None, :]
        eye = np.eye(n)
        w_post = 0.0 if self.home is None else cfg.posture_weight          # no home: no posture term
        P = 2 * (JW @ J + (w_post + cfg.damping) * eye)
        posture = np.zeros((N, n)) if self.home is None else cfg.posture_gain * (self.home - q_safe)
        c = -2 * (np.einsum("nij,nj->ni", JW, tw) + w_post * posture)
        m = cfg.limit_margin
        lo = np.maximum(-self.qd_max, np.minimum((self.lower + m - q_safe) / h, 0.0))
        hi = np.minimum(self.qd_max, np.maximum((self.upper - m - q_safe) / h, 0.0))
        active = d < cfg.detection_distance
        lo_c = np.where(active, -cfg.damper_gain * (d - cfg.min_distance), -_INF)     # m over the horizon
        A_rows = G * h                                                # (N, R, n)
        rows, cols = self._triu
        self.osqp_time[:] = 0.0
        shrink = 2 * (cfg.eps_abs + cfg.eps_rel * max(1.0, float(self.qd_max.max())))
        for w in np.flatnonzero(valid):
            Ax = np.concatenate([np.ones((n, 1)), A_rows[w].T], axis=1).ravel()
            l, u = np.r_[lo[w], lo_c[w]], np.r_[hi[w], np.full(self.n_rows, _INF)]
            mid = (l + u) / 2
            l_in, u_in = np.minimum(l + shrink, mid), np.maximum(u - shrink, mid)
            free = _free_optimum(P[w], c[w], A_rows[w], l_in, u_in)
            if free is not None:
                qd[w] = free
                continue
            prob = self._solvers[w]
            t0 = time.perf_counter()
            prob.update(Px=P[w][rows, cols], q=c[w], Ax=Ax, l=l_in, u=u_in)
            res = prob.solve(raise_error=False)
            self.osqp_time[w] = time.perf_counter() - t0
            status[w], qd[w] = self._accept(res, Ax, l, u)
        self.status = status
        return qd, status

    def _accept(self, res, Ax: np.ndarray, l: np.ndarray, u: np.ndarray) -> tuple[int, np.ndarray]:
        """(status, qd): OSQP's status mapped to QPStatus, and the solution re-checked against l <= A x <= u."""
        n = self.n
        zero = np.zeros(n)
        sv = res.info.status_val
        if sv in (osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE, osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE):
            return int(QPStatus.INFEASIBLE), zero
        x = np.asarray(res.x, dtype=float)
        if sv != osqp.SolverStatus.OSQP_SOLVED or not np.isfinite(x).all():
            return int(QPStatus.NOT_CONVERGED), zero
        Ax_val = np.r_[x, Ax.reshape(n, -1)[:, 1:].T @ x]
        if np.any(Ax_val < l - self.config.check_tol) or np.any(Ax_val > u + self.config.check_tol):
            return int(QPStatus.NOT_CONVERGED), zero
        return int(QPStatus.OK), x
