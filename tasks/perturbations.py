"""Evaluation-time perturbations of the physics, the servos and the sensing (transfer suite, ablations).

A `Perturbation` changes one evaluation away from the nominal task; the identity (`Perturbation()`)
is the nominal evaluation. `GraspLiftEnv(perturbation=...)` applies it; it never enters training.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from bgr.errors import UsageError
from bgr.tasks.assignments import parse_assignments

_FACTORS = ("kp_factor", "kd_factor", "v_max_factor", "friction_factor", "mass_factor")


@dataclass(frozen=True)
class Perturbation:
    """Factors multiply the nominal values; latency and encoder errors are added on top of them."""

    name: str = "nominal"
    kp_factor: float = 1.0            # hand servo stiffness
    kd_factor: float = 1.0            # hand servo damping
    v_max_factor: float = 1.0         # hand joint-velocity bound of the velocity field (Eq. 4)
    friction_factor: float = 1.0      # object friction
    mass_factor: float = 1.0          # object mass (inertia follows)
    latency_steps: int = 0            # policy actions applied this many policy steps late
    encoder_noise_std: float = 0.0    # rad, Gaussian noise on every hand joint reading the policy sees
    encoder_offset: float = 0.0       # rad, constant bias on every hand joint reading the policy sees
    policy_rate_hz: float | None = None   # None: the task's rate (11.9 Hz); else the policy runs at this rate

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Perturbation.name: expected a non-empty string, got {self.name!r}")
        for f in _FACTORS:
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"Perturbation.{f}: expected a finite factor > 0, got {v!r}")
        k = self.latency_steps
        integral = isinstance(k, int) or (isinstance(k, float) and k.is_integer())
        if isinstance(k, bool) or not integral or k < 0:
            raise ValueError(f"Perturbation.latency_steps: expected an integer >= 0 (policy steps), got {k!r}")
        object.__setattr__(self, "latency_steps", int(k))
        s = self.encoder_noise_std
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(s) or s < 0:
            raise ValueError(f"Perturbation.encoder_noise_std: expected a finite std >= 0 in rad, got {s!r}")
        o = self.encoder_offset
        if isinstance(o, bool) or not isinstance(o, (int, float)) or not math.isfinite(o):
            raise ValueError(f"Perturbation.encoder_offset: expected a finite offset in rad, got {o!r}")
        r = self.policy_rate_hz
        if r is not None and (isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) or r <= 0):
            raise ValueError(f"Perturbation.policy_rate_hz: expected None (the task's rate) or a rate > 0 in Hz, "
                             f"got {r!r}")

    @property
    def encoder_error(self) -> bool:
        """Whether the policy's hand joint readings are perturbed (noise or offset)."""
        return self.encoder_noise_std > 0 or self.encoder_offset != 0

    def physics_steps_per_policy(self, dt: float, nominal: int) -> int:
        """Physics steps of `dt` s per policy step: `nominal` at the task's rate, else round(1 / (rate dt))."""
        if self.policy_rate_hz is None:
            return int(nominal)
        n = int(round(1.0 / (self.policy_rate_hz * dt)))
        if n < 1:
            raise ValueError(f"Perturbation.policy_rate_hz: {self.policy_rate_hz} Hz is faster than the physics "
                             f"step ({1 / dt:.0f} Hz); expected at most one policy step per physics step")
        return n

    def as_dict(self) -> dict:
        """Plain JSON-ready fields (reports, certificates)."""
        return asdict(self)


def parse_perturbation(items: list[str] | tuple[str, ...]) -> Perturbation:
    """A Perturbation from command-line `FIELD=VALUE` items (`bgr eval --perturb friction_factor=1.5`).

    Each FIELD is a Perturbation field other than `name`; the name is the items joined by spaces, so
    reports say what was changed. No items: the nominal evaluation.
    """
    known = [f.name for f in fields(Perturbation) if f.name != "name"]
    texts = parse_assignments(items, known, "--perturb", "friction_factor=1.5")
    if not texts:
        return Perturbation()
    values: dict[str, float | int | None] = {}
    for key, text in texts.items():
        if key == "policy_rate_hz" and text.lower() == "none":
            values[key] = None
            continue
        try:
            values[key] = int(text) if key == "latency_steps" else float(text)
        except ValueError:
            kind = "an integer" if key == "latency_steps" else "a number"
            raise UsageError(f"--perturb {key}={text}: {key} expects {kind}, got {text!r}") from None
    return Perturbation(" ".join(f"{k}={v}" for k, v in values.items()), **values)


def draw_encoder_error(p: Perturbation, n: int, dof: int, rng: np.random.Generator) -> np.ndarray:
    """Encoder errors (n, dof) of one hand reading per world: the offset plus N(0, std^2) noise per joint
    (noise drawn from `rng` only when std > 0)."""
    err = np.full((n, dof), float(p.encoder_offset))
    if p.encoder_noise_std > 0:
        err += p.encoder_noise_std * rng.standard_normal((n, dof))
    return err


def delay_actions(pending: np.ndarray, valid: np.ndarray,
                  action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One step of a latency FIFO of k actions per world, oldest first ((N, k, A) actions, (N, k) valid flags):
    push this step's actions, pop the ones given k steps ago. Returns (applied (N, A), whether each was
    given (N,), the new actions, the new flags); k = 0: `action` itself, all given."""
    if pending.shape[1] == 0:
        return action, np.ones(len(action), bool), pending, valid
    applied, given = pending[:, 0].copy(), valid[:, 0].copy()
    pending = np.concatenate([pending[:, 1:], action[:, None]], axis=1)
    valid = np.concatenate([valid[:, 1:], np.ones((len(action), 1), bool)], axis=1)
    return applied, given, pending, valid
