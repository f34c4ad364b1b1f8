"""The stateful safety layer: arm and hand commands in, one safe full-robot command out, every intervention logged.

Per group and per call (once per low-level period), in this order:
1. watchdog: a missing command, or one older than `*_stale_s`, is not used; older than `timeout_s`
   (either group) latches a stop with cause `watchdog_timeout`;
2. `non_finite`: a command with a NaN/inf is refused whole; `position_limit` (refuse): a command more
   than `limit_tolerance_rad` past a limit is refused whole too (it is a broken command, not a
   rounding: following its clipped version drives the arm into its limit, where the position, rate
   and torque clips take turns and the arm never comes to rest);
3. `position_limit` (clip to the YAML limits: what is left is within the tolerance), `velocity_limit` (clip the velocity feed-forward),
   `rate_limit` (step from the last safe command <= v_max * period), `torque_limit` (static servo
   torque kp |q - q_measured| <= the YAML effort: position within effort/kp of the measurement).
What is not used is replaced: the hand holds its last safe command (its grip); the arm, which may
be moving, does not hold a position (a held position is an unbounded deceleration) but follows the
closed-form stop profile (bgr.real.safety.stop) from its last safe position and velocity, at most
`arm_deceleration` per joint (the YAML's arm.max_acceleration by default), and then rests. A stale arm command resumes when fresh ones come back;
a latched stop (`estop`, `watchdog_timeout`) lasts until `reset`, and holds the hand's grip too.
A last check replaces any non-finite output by the last safe command, so NaN never reaches a driver.

Each rule that starts acting is logged once (one JSON line) and again only after it has cleared,
so a servo saturated through a whole grasp is one line, not one per millisecond.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bgr.real.driver import JointCommand
from bgr.real.safety import rules
from bgr.real.safety.log import Intervention, InterventionLog
from bgr.real.safety.stop import stop_duration, stop_profile
from bgr.robot.spec import RobotSpec


@dataclass(frozen=True)
class SafetyConfig:
    """Limits not in the robot YAML, and the watchdog's timing (s)."""

    period_s: float = 0.001                 # the low-level loop's period: one call per period
    position_margin_rad: float = 0.0        # keep this far inside the YAML's joint limits
    # None: from the robot YAML (arm.max_velocity, arm.max_acceleration), else the fallback below.
    # The hand has no velocity limit in the YAML: None gives 1.2 x its Eq. 4 v_max.
    arm_velocity_rad_s: float | None = None
    hand_velocity_rad_s: float | None = None
    arm_deceleration_rad_s2: float | None = None    # per joint, during a stop
    arm_stale_s: float = 0.025              # 5 periods of the 200 Hz arm module
    hand_stale_s: float = 0.25              # 3 periods of the 11.9 Hz hand policy
    timeout_s: float = 0.5                  # a command this stale latches a stop
    torque_limit: bool = True
    # A command up to this far past a limit is clipped; further, refused (the low-level loop's
    # extrapolation over one 5 ms arm period at ARM_QD_MAX 1.5 rad/s can overshoot by 7.5 mrad).
    limit_tolerance_rad: float = 0.02


@dataclass(frozen=True)
class GroupLimits:
    """Limits of one joint group, arrays in the group's joint order (rad, rad/s, N m, N m/rad)."""

    name: str
    joints: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    kp: np.ndarray


# Fallbacks where neither the config nor the robot YAML gives a value: below the slowest Rizon 4
# joint's 2.09 rad/s (data sheet) and its YAML's 3 rad/s^2.
ARM_VELOCITY_FALLBACK = 1.0
ARM_DECELERATION_FALLBACK = 2.0


def _per_joint(explicit: float | None, from_spec: np.ndarray | None, fallback: float, n: int) -> np.ndarray:
    if explicit is not None:
        return np.full(n, float(explicit))
    return np.asarray(from_spec, dtype=np.float64).copy() if from_spec is not None else np.full(n, fallback)


def group_limits(spec: RobotSpec, config: SafetyConfig) -> tuple[GroupLimits, GroupLimits]:
    """The arm's and the hand's limits from the robot spec, completed by the config."""
    arm_v = _per_joint(config.arm_velocity_rad_s, spec.arm_max_velocity, ARM_VELOCITY_FALLBACK, spec.arm.dof)
    hand_v = _per_joint(config.hand_velocity_rad_s, None, 1.2 * spec.hand.v_max, spec.hand.group.dof)
    out = []
    for name, group, v in (("arm", spec.arm, arm_v), ("hand", spec.hand.group, hand_v)):
        m = config.position_margin_rad
        out.append(GroupLimits(name, group.joints, group.lower + m, group.upper - m, v,
                               group.effort.copy(), group.kp.copy()))
    return out[0], out[1]


@dataclass(frozen=True)
class GroupCommand:
    """A command for one group: positions [rad], optional velocities [rad/s], `stamp` [s] when it was made."""

    position: np.ndarray
    stamp: float
    velocity: np.ndarray | None = None


class SafetyLayer:
    """Filters each period's arm and hand commands into one safe `JointCommand` for the full robot."""

    def __init__(self, spec: RobotSpec, config: SafetyConfig = SafetyConfig(), log: InterventionLog | None = None):
        self.spec, self.config = spec, config
        self.arm_limits, self.hand_limits = group_limits(spec, config)
        self.arm_deceleration = _per_joint(config.arm_deceleration_rad_s2, spec.arm_max_acceleration,
                                           ARM_DECELERATION_FALLBACK, spec.arm.dof)
        self.log = log if log is not None else InterventionLog()
        self.latched: str | None = None       # cause of a latched stop
        self._active: set[tuple] = set()
        self._started: float | None = None

    # ------------------------------------------------------------------ control
    def start(self, q_measured: np.ndarray, now: float) -> None:
        """Begin from the measured posture (clipped into the limits), at rest."""
        q = np.asarray(q_measured, dtype=np.float64)
        self._last = {}
        for lim, sl in ((self.arm_limits, self.spec.arm_slice), (self.hand_limits, self.spec.hand_slice)):
            self._last[lim.name] = np.clip(q[sl], lim.lower, lim.upper)
        self._arm_velocity = np.zeros(self.spec.arm.dof)
        self._stop: tuple[float, np.ndarray, np.ndarray] | None = None
        self._started = self._last_time = now
        self.latched = None
        self._active = set()

    reset = start

    def estop(self, now: float, cause: str = "estop", detail: str = "") -> None:
        """Latch a stop: the arm decelerates to rest within its bound, the hand keeps its grip, until `reset`."""
        if self.latched is None:
            self.latched = cause
            self.log.record(Intervention(now, cause, "arm", "stop", detail=detail))

    @property
    def stopped(self) -> bool:
        """A stop is latched and the arm has come to rest."""
        if self.latched is None or self._stop is None:
            return False
        return self._stop_time >= stop_duration(self._stop[2], self.arm_deceleration)

    # ------------------------------------------------------------------- filter
    def filter(self, now: float, q_measured: np.ndarray, arm: GroupCommand | None,
               hand: GroupCommand | None) -> JointCommand:
        """The safe full-robot command for this period (arm then hand joints)."""
        if self._started is None:
            raise RuntimeError("SafetyLayer.filter before start()")
        q_meas = np.asarray(q_measured, dtype=np.float64)
        events: list[Intervention] = []
        if self.latched is None:
            hand_q, hand_v, hand_ok = self._group(now, self.hand_limits, hand, q_meas[self.spec.hand_slice],
                                                  self.config.hand_stale_s, events)
            arm_q, arm_v, arm_ok = self._group(now, self.arm_limits, arm, q_meas[self.spec.arm_slice],
                                               self.config.arm_stale_s, events)
        else:                                   # latched: commands are not looked at until reset
            hand_ok = arm_ok = False
        if self.latched is not None or not arm_ok:
            arm_q, arm_v = self._stopping(now, events)
        else:
            self._stop = None
        if self.latched is not None or not hand_ok:
            hand_q, hand_v = self._last["hand"], np.zeros_like(self._last["hand"])
        q = np.concatenate([arm_q, hand_q])
        qd = np.concatenate([arm_v, hand_v])
        if not (np.isfinite(q).all() and np.isfinite(qd).all()):        # defence in depth
            events.append(self._event(now, "non_finite", "output", "hold", np.flatnonzero(~np.isfinite(q + qd)),
                                      q + qd, np.full(q.shape, np.nan), self.spec.joint_names))
            q = np.concatenate([self._last["arm"], self._last["hand"]])
            qd = np.zeros_like(q)
        n_arm = self.spec.arm.dof
        self._arm_velocity = (q[:n_arm] - self._last["arm"]) / self.config.period_s
        self._last = {"arm": q[:n_arm].copy(), "hand": q[n_arm:].copy()}
        self._last_time = now
        self._emit(events)
        return JointCommand(position=q, velocity=qd)

    # ---------------------------------------------------------------- internals
    def _event(self, now, cause, group, action, idx, values, limits, joints) -> Intervention:
        idx = list(idx)
        return Intervention(now, cause, group, action, tuple(joints[i] for i in idx),
                            tuple(float(values[i]) for i in idx), tuple(float(limits[i]) for i in idx))

    def _group(self, now, lim: GroupLimits, cmd: GroupCommand | None, q_meas: np.ndarray, stale_s: float,
               events: list) -> tuple[np.ndarray, np.ndarray, bool]:
        """Watchdog, then the rules; returns (q, qd, usable). Unusable: the caller substitutes."""
        last = self._last[lim.name]
        age = now - (cmd.stamp if cmd is not None else self._started)
        if cmd is None or age > stale_s:
            cause = "missing_command" if cmd is None else "stale_command"
            events.append(Intervention(now, cause, lim.name, "hold" if lim.name == "hand" else "stop",
                                       values=(age,), limits=(stale_s,)))
            if age > self.config.timeout_s and self.latched is None:
                self.latched = "watchdog_timeout"
                events.append(Intervention(now, "watchdog_timeout", lim.name, "stop", values=(age,),
                                           limits=(self.config.timeout_s,)))
            return last, np.zeros_like(last), False
        q = np.asarray(cmd.position, dtype=np.float64).reshape(-1)
        qd = np.zeros_like(q) if cmd.velocity is None else np.asarray(cmd.velocity, dtype=np.float64).reshape(-1)
        if q.shape != last.shape or qd.shape != last.shape:
            raise ValueError(f"{lim.name} command: expected {last.size} joints, got {q.shape} / {qd.shape}")
        bad = rules.non_finite(np.concatenate([q, qd]))
        if bad:
            idx = sorted({h.joint % q.size for h in bad})
            events.append(self._event(now, "non_finite", lim.name, "refuse", idx, q + qd, np.full(q.shape, np.nan),
                                      lim.joints))
            return last, np.zeros_like(last), False
        far = rules.beyond_limits(q, lim.lower, lim.upper, self.config.limit_tolerance_rad)
        if far:
            events.append(Intervention(now, "position_limit", lim.name, "refuse", tuple(lim.joints[h.joint] for h in far),
                                       tuple(h.value for h in far), tuple(h.limit for h in far),
                                       detail=f"more than {self.config.limit_tolerance_rad} rad past the limit"))
            return last, np.zeros_like(last), False
        steps = [("position_limit", lambda x: rules.clip_position(x, lim.lower, lim.upper)),
                 ("rate_limit", lambda x: rules.rate_limit(x, last, lim.velocity, self.config.period_s))]
        if self.config.torque_limit:
            steps.append(("torque_limit", lambda x: rules.torque_limit(x, q_meas, lim.effort, lim.kp)))
        steps.append(("position_limit", lambda x: rules.clip_position(x, lim.lower, lim.upper)))
        qd, hits = rules.clip_velocity(qd, lim.velocity)
        self._collect(now, "velocity_limit", lim, hits, events)
        for cause, rule in steps:
            q, hits = rule(q)
            self._collect(now, cause, lim, hits, events)
        return q, qd, True

    def _collect(self, now, cause, lim: GroupLimits, hits: list, events: list) -> None:
        if hits:
            events.append(Intervention(now, cause, lim.name, "clip", tuple(lim.joints[h.joint] for h in hits),
                                       tuple(h.value for h in hits), tuple(h.limit for h in hits)))

    def _stopping(self, now: float, events: list) -> tuple[np.ndarray, np.ndarray]:
        """The arm's stop profile from the last safe position and velocity at the moment it began."""
        if self._stop is None:     # the profile starts where the last output left off, one call ago
            self._stop = (self._last_time, self._last["arm"].copy(), self._arm_velocity.copy())
        t0, q0, v0 = self._stop
        self._stop_time = now - t0
        q, v = stop_profile(q0, v0, self.arm_deceleration, self._stop_time)
        lim = self.arm_limits
        clipped = np.clip(q, lim.lower, lim.upper)
        v = np.where(clipped != q, 0.0, v)
        return clipped, v

    def _emit(self, events: list[Intervention]) -> None:
        """Log each intervention that was not active in the previous period (onset only)."""
        active = set()
        for e in events:
            key = (e.cause, e.group, e.action, e.joints)
            if key not in self._active and key not in active:
                self.log.record(e)
            active.add(key)
        self._active = active
