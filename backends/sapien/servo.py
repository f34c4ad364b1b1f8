"""Eq. 5 on PhysX: an implicit joint drive for the PD part, a joint force for gravity and saturation (pure).

The servo law (backends/base.py) plus the joint's passive damping d is

    tau = clip(kp (q_cmd - q) + kd (qd_cmd - qd) + tau_g, -effort, effort) - d qd.

A PhysX force-mode drive exerts K (x_t - q) + D (v_t - qd) evaluated implicitly (at the end of
the step) inside the solver, which keeps stiff gains stable on light finger links where an
explicit torque diverges. Per joint and physics step, with the law evaluated at the start of
the step:
- unsaturated (|kp (q_cmd - q) + kd (qd_cmd - qd) + tau_g| <= effort): drive K = kp, D = kd + d,
  x_t = q_cmd, v_t = kd qd_cmd / D, and the joint force tau_g (exact, from compute_passive_force);
- saturated: the servo is a constant torque, so drive K = 0, D = d (passive damping only) and the
  joint force is the clipped value +-effort.

Gravity goes through the joint force rather than into the drive target (x_t = q_cmd + tau_g / kp)
because PhysX's TGS solver leaves a small steady error in a drive that carries a static load.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ServoGains:
    """Per-joint SI gains, passive damping and effort of the servo (arrays of one shape)."""

    kp: np.ndarray
    kd: np.ndarray
    damping: np.ndarray
    effort: np.ndarray

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "damping", "effort"):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if np.any(value < 0):
                raise ValueError(f"ServoGains.{name}: expected values >= 0")
            object.__setattr__(self, name, value)

    @property
    def drive_damping(self) -> np.ndarray:
        """D of an unsaturated joint: kd + d."""
        return self.kd + self.damping

    @property
    def velocity_factor(self) -> np.ndarray:
        """v_t / qd_cmd of an unsaturated joint: kd / (kd + d), 0 where both are 0."""
        big_d = self.drive_damping
        return np.where(big_d > 0, self.kd / np.where(big_d > 0, big_d, 1.0), 0.0)


@dataclass(frozen=True)
class ServoStep:
    """What to write into PhysX for one physics step."""

    saturated: np.ndarray    # bool per joint
    stiffness: np.ndarray    # drive K
    damping: np.ndarray      # drive D
    x_t: np.ndarray          # drive position target
    v_t: np.ndarray          # drive velocity target
    force: np.ndarray        # joint force (set_qf)


def servo_step(g: ServoGains, q, qd, q_cmd, qd_cmd, tau_g, d_on=None, v_factor=None) -> ServoStep:
    """Drive parameters, targets and joint force that give the servo law for one step from (q, qd).

    d_on, v_factor: `g.drive_damping` and `g.velocity_factor`, passed in by callers that step often.
    """
    d_on = g.drive_damping if d_on is None else d_on
    v_factor = g.velocity_factor if v_factor is None else v_factor
    total = g.kp * (q_cmd - q) + g.kd * (qd_cmd - qd) + tau_g
    sat = np.abs(total) > g.effort
    v_on = v_factor * qd_cmd
    if not sat.any():
        return ServoStep(saturated=sat, stiffness=g.kp, damping=d_on, x_t=q_cmd, v_t=v_on, force=tau_g)
    return ServoStep(
        saturated=sat,
        stiffness=np.where(sat, 0.0, g.kp),
        damping=np.where(sat, g.damping, d_on),
        x_t=q_cmd,
        v_t=np.where(sat, 0.0, v_on),
        force=np.where(sat, np.clip(total, -g.effort, g.effort), tau_g),
    )


def servo_torque(s: ServoStep, q, qd) -> np.ndarray:
    """The total joint torque of a step's drive and force at state (q, qd) (drive evaluated there)."""
    return s.stiffness * (s.x_t - np.asarray(q)) + s.damping * (s.v_t - np.asarray(qd)) + s.force
