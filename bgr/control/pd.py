"""Joint-space PD with gravity compensation (paper Eq. 5), the servo every backend applies."""

from __future__ import annotations

import numpy as np


def pd_torque(q, qd, q_cmd, qd_cmd, kp, kd, tau_g, effort) -> np.ndarray:
    """tau = clip(Kp (q_cmd - q) + Kd (qd_cmd - qd) + tau_g, -effort, effort).

    All arguments broadcast against (N, n): kp, kd and effort may be scalars, (n,) per joint or
    (N, n) per world; tau_g may be 0 (no compensation). Kp, Kd are diagonal gains, so they act
    elementwise. Effort must be non-negative (it is the actuator's symmetric torque limit).
    """
    q = np.asarray(q, dtype=float)
    effort = np.asarray(effort, dtype=float)
    if np.any(effort < 0):
        raise ValueError(f"pd_torque: effort must be >= 0, got min {effort.min()}")
    tau = (np.asarray(kp, dtype=float) * (np.asarray(q_cmd, dtype=float) - q)
           + np.asarray(kd, dtype=float) * (np.asarray(qd_cmd, dtype=float) - np.asarray(qd, dtype=float))
           + np.asarray(tau_g, dtype=float))
    return np.clip(tau, -effort, effort)
