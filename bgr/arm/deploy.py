"""Deployment arm modules behind the two-signal interface: pick-and-place, reactive tracking, the lightbulb routine.

Each reads only ArmInput (palm pose, object estimate, grasp score, time) and answers ArmCommand (palm
target, engage g_t), like the training FSM whose reach-and-engage logic they share (ReachEngageArm:
reach to the estimate plus the task's palm offset, engage within engage_distance, freeze the target).
The grasp score alone says when the object is held (score > gamma_hi) or lost (< gamma_lo). Phases
advance per world on measured palm poses and phase times, vectorised over N worlds.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from bgr.arm.fsm import Phase, ReachEngageArm, TrainingArm, TrainingArmConfig
from bgr.arm.interface import ArmCommand, ArmInput
from bgr.arm.target import TargetSource
from bgr.fields import require_non_negative, require_positive
from bgr.geometry import quat_mul


def yaw_about(pose: np.ndarray, axis_xy: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Poses (N, 7) turned by `angle` (N,) rad about vertical axes through axis_xy (N, 2): position and orientation."""
    c, s = np.cos(angle), np.sin(angle)
    rel = pose[:, :2] - axis_xy
    out = pose.copy()
    out[:, 0] = axis_xy[:, 0] + c * rel[:, 0] - s * rel[:, 1]
    out[:, 1] = axis_xy[:, 1] + s * rel[:, 0] + c * rel[:, 1]
    rz = np.stack([np.cos(angle / 2), np.zeros_like(angle), np.zeros_like(angle), np.sin(angle / 2)], axis=1)
    out[:, 3:] = quat_mul(rz, pose[:, 3:])
    return out


def _near(arm_input: ArmInput, target: np.ndarray, tol: float) -> np.ndarray:
    return np.linalg.norm(arm_input.palm_pose[:, :3] - target[:, :3], axis=1) < tol


class _PhasedArm(ReachEngageArm):
    """ReachEngageArm with named phases, the time each world entered its current phase, and a final phase."""

    DONE: int = -1      # the phase in which the module's routine is over

    def __init__(self, num_envs: int, geometry: TrainingArmConfig):
        if not isinstance(geometry, TrainingArmConfig):
            raise TypeError(f"{type(self).__name__}(geometry): expected TrainingArmConfig, got {type(geometry).__name__}")
        super().__init__(num_envs, geometry)
        self.phase_start = np.zeros(self.num_envs)

    def reset(self, env_ids, arm_input: ArmInput) -> None:
        super().reset(env_ids, arm_input)
        self.phase_start[self._env_ids(env_ids)] = arm_input.time[self._env_ids(env_ids)]

    def _decide_phase(self, arm_input: ArmInput) -> np.ndarray:
        return self.phase

    @property
    def done(self) -> np.ndarray:
        """(N,) bool: the routine is over (the evaluation ends such episodes)."""
        return self.phase == self.DONE

    def _enter(self, mask: np.ndarray, phase: int, arm_input: ArmInput) -> None:
        self.phase = np.where(mask, phase, self.phase)
        self.phase_start = np.where(mask, arm_input.time, self.phase_start)

    def _in_phase(self, arm_input: ArmInput) -> np.ndarray:
        return arm_input.time - self.phase_start


# ----------------------------------------------------------------------------- pick-and-place
class PickPlacePhase(IntEnum):
    REACH = 0
    LIFT = 1
    CARRY = 2
    LOWER = 3
    SETTLE = 4
    RELEASE = 5
    RETREAT = 6
    DONE = 7


@dataclass(frozen=True)
class PickPlaceConfig:
    """Timing and tolerances of pick-and-place (SI units).

    hold_s: time held at the lift pose (from when the palm arrived there) before carrying (2 s: the
    protocol's hold, so its objects-grasped figure applies); arrive_tol: palm distance (m) that counts as
    arrived at the lift pose and ends CARRY and RETREAT.
    Set-down: LOWER moves the palm target down from the carry pose at lower_speed (m/s), at most
    lower_depth below the grasp height, and ends when the object is down (the source sees it within
    rest_tol of the height it was picked at, once it has seen it lifted; or the palm lags the target by
    stall_lag: the table holds it) or after lower_timeout_s; SETTLE then holds the palm where it stopped, closed, for
    settle_s (the carried object stops swinging), and RELEASE opens the hand (g = 0) for release_s.
    """

    hold_s: float = 2.0
    arrive_tol: float = 0.02
    lower_speed: float = 0.05
    lower_depth: float = 0.03
    rest_tol: float = 0.004
    stall_lag: float = 0.03
    lower_timeout_s: float = 6.0
    settle_s: float = 0.4
    release_s: float = 0.8

    def __post_init__(self) -> None:
        require_non_negative(self, "hold_s", "lower_depth", "settle_s", "release_s")
        require_positive(self, "arrive_tol", "lower_speed", "rest_tol", "stall_lag", "lower_timeout_s")


class PickPlaceArm(_PhasedArm):
    """Reach, engage, lift when the score says held, carry to the source's place position, set down, release, retreat.

    The grip offset (palm minus object, horizontal) is read from the source when the hold ends; the carry
    target puts the object over the place position with that offset. The set-down descends slowly until
    the object is on the table (seen back at its pick height, or the palm blocked), holds still, and only
    then opens the hand, so the object is neither dropped nor let go while swinging. A score below
    gamma_lo while lifted sends the arm back to the grasp pose (re-grasp).
    """

    DONE = int(PickPlacePhase.DONE)

    def __init__(self, num_envs: int, geometry: TrainingArmConfig, source: TargetSource,
                 config: PickPlaceConfig = PickPlaceConfig()):
        super().__init__(num_envs, geometry)
        if not isinstance(source, TargetSource):
            raise TypeError(f"PickPlaceArm(source): expected a TargetSource, got {type(source).__name__}")
        self.source, self.pp = source, config
        N = self.num_envs
        self.grip = np.zeros((N, 2))              # palm - object (x, y) when the carry began
        self.pick_z = np.full(N, np.nan)          # the source's object height when the hand engaged (at rest)
        self.set_pose = np.full((N, 7), np.nan)   # where the palm stopped when the object touched down
        self.seen_up = np.zeros(N, dtype=bool)    # the source has seen the object above its pick height
        self.held_since = np.full(N, np.nan)      # when the palm arrived at the lift pose (NaN: not there)

    @property
    def lifting(self) -> np.ndarray:
        return np.isin(self.phase, (PickPlacePhase.LIFT, PickPlacePhase.CARRY, PickPlacePhase.LOWER,
                                    PickPlacePhase.SETTLE))

    def reset(self, env_ids, arm_input: ArmInput) -> None:
        super().reset(env_ids, arm_input)
        ids = self._env_ids(env_ids)
        self.grip[ids], self.pick_z[ids], self.set_pose[ids], self.seen_up[ids] = 0.0, np.nan, np.nan, False
        self.held_since[ids] = np.nan

    def act(self, arm_input: ArmInput) -> ArmCommand:
        self._check(arm_input)
        P, g, pp = PickPlacePhase, self.config, self.pp
        goals = self.source.targets(arm_input)
        was_engaged = self.engaged.copy()
        reach = self._update_engage(arm_input)
        self.pick_z = np.where(self.engaged & ~was_engaged, goals.object[:, 2], self.pick_z)
        lift = self.lift_target(reach)
        t, s, ph = self._in_phase(arm_input), arm_input.score, self.phase
        self._enter(self.engaged & (ph == P.REACH) & (s > g.gamma_hi), P.LIFT, arm_input)
        self._enter(np.isin(ph, (P.LIFT, P.CARRY)) & (s < g.gamma_lo), P.REACH, arm_input)
        at_lift = (self.phase == P.LIFT) & _near(arm_input, lift, pp.arrive_tol)
        self.held_since = np.where(at_lift, np.where(np.isnan(self.held_since), arm_input.time, self.held_since),
                                   np.nan)
        with np.errstate(invalid="ignore"):
            carry = at_lift & (s >= g.gamma_lo) & (arm_input.time - self.held_since >= pp.hold_s)
        self.grip = np.where(carry[:, None], arm_input.palm_pose[:, :2] - goals.object[:, :2], self.grip)
        self._enter(carry, P.CARRY, arm_input)
        place_high = lift.copy()
        place_high[:, :2] = goals.place[:, :2] + self.grip
        self._enter((ph == P.CARRY) & (s >= g.gamma_lo) & _near(arm_input, place_high, pp.arrive_tol), P.LOWER,
                    arm_input)
        ph, t = self.phase, self._in_phase(arm_input)
        lowering = place_high.copy()
        lowering[:, 2] = np.maximum(place_high[:, 2] - pp.lower_speed * t, reach[:, 2] - pp.lower_depth)
        with np.errstate(invalid="ignore"):
            self.seen_up |= self.lifting & (goals.object[:, 2] > self.pick_z + 2 * pp.rest_tol)
            down = self.seen_up & (goals.object[:, 2] < self.pick_z + pp.rest_tol) | \
                (arm_input.palm_pose[:, 2] - lowering[:, 2] > pp.stall_lag)
        touched = (ph == P.LOWER) & (down | (t >= pp.lower_timeout_s))
        self.set_pose = np.where(touched[:, None], np.concatenate([arm_input.palm_pose[:, :3], lowering[:, 3:]], axis=1),
                                 self.set_pose)
        self._enter(touched, P.SETTLE, arm_input)
        self._enter((ph == P.SETTLE) & (t >= pp.settle_s), P.RELEASE, arm_input)
        self._enter((ph == P.RELEASE) & (t >= pp.release_s), P.RETREAT, arm_input)
        retreat = self.set_pose.copy()
        retreat[:, 2] = place_high[:, 2]
        self._enter((ph == P.RETREAT) & _near(arm_input, retreat, pp.arrive_tol), P.DONE, arm_input)
        ph = self.phase
        target = np.select([c[:, None] for c in (ph == P.REACH, ph == P.LIFT, ph == P.CARRY, ph == P.LOWER,
                                                  (ph == P.SETTLE) | (ph == P.RELEASE))],
                           [reach, lift, place_high, lowering, self.set_pose], retreat)
        return ArmCommand(palm_target=target, engage=self.engaged & (ph < P.RELEASE))


# ----------------------------------------------------------------------------- tracking
@dataclass(frozen=True)
class TrackingConfig:
    """retarget_distance (m): an engaged hand that does not hold yet lets go and follows again once the
    object estimate has moved this far from where it engaged."""

    retarget_distance: float = 0.03

    def __post_init__(self) -> None:
        if not self.retarget_distance > 0:
            raise ValueError(f"TrackingConfig.retarget_distance: must be > 0, got {self.retarget_distance}")


class TrackingArm(TrainingArm):
    """Reactive tracking: the reach target follows the live object estimate, and a grasp that is not held
    yet is abandoned (g = 0, target unfrozen) when the estimate moves away; lift/hold as the training FSM."""

    def __init__(self, num_envs: int, geometry: TrainingArmConfig, config: TrackingConfig = TrackingConfig()):
        super().__init__(num_envs, geometry)
        self.tracking = config

    def act(self, arm_input: ArmInput) -> ArmCommand:
        self._check(arm_input)
        live = self.live_reach_target(arm_input)
        with np.errstate(invalid="ignore"):
            moved = np.linalg.norm(live[:, :3] - self.frozen_target[:, :3], axis=1) > self.tracking.retarget_distance
        drop = self.engaged & (self.phase == Phase.REACH) & moved
        self.engaged &= ~drop
        self.frozen_target[drop] = np.nan
        self.engage_time[drop] = np.nan
        return super().act(arm_input)


# ----------------------------------------------------------------------------- lightbulb
class BulbPhase(IntEnum):
    REACH = 0
    WAIT = 1
    ROTATE = 2
    RELEASE = 3
    RETURN = 4
    DESCEND = 5
    DONE = 6


@dataclass(frozen=True)
class LightbulbConfig:
    """The routine (SI units): `repetitions` strokes of `angle` rad about the bulb's vertical axis (+z).

    rate: rad/s at which the wrist target turns (it follows an arc about the bulb, not a chord);
    rotate_timeout_s ends a stroke the socket stalls; release_s: hand open before turning back;
    clearance: the open hand turns back this far above the grasp pose (m), then descends;
    arrive_tol (m) and angle_tol (rad) end RETURN; DESCEND ends within the engage distance of the grasp
    pose (the open fingers may rest on the bulb) or after descend_timeout_s.
    """

    angle: float = np.pi / 4
    repetitions: int = 5
    rate: float = 0.8
    rotate_timeout_s: float = 3.0
    release_s: float = 0.4
    clearance: float = 0.02
    arrive_tol: float = 0.01
    angle_tol: float = 0.08
    descend_timeout_s: float = 1.5

    def __post_init__(self) -> None:
        if not 0 < self.angle < np.pi:
            raise ValueError(f"LightbulbConfig.angle: must be in (0, pi), got {self.angle}")
        if int(self.repetitions) != self.repetitions or self.repetitions < 1:
            raise ValueError(f"LightbulbConfig.repetitions: must be a positive integer, got {self.repetitions}")
        require_positive(self, "rate", "rotate_timeout_s", "arrive_tol", "angle_tol", "descend_timeout_s")
        require_non_negative(self, "release_s", "clearance")


def _yaw(quat: np.ndarray) -> np.ndarray:
    """Rotation about world z of each wxyz quaternion (N, 4) (its x axis' heading)."""
    w, x, y, z = quat.T
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class LightbulbArm(_PhasedArm):
    """Engage, wait for the score, turn the wrist by `angle` about the bulb, release, turn back, re-engage; N times.

    `strokes` (N,) counts the strokes whose RELEASE began (the bulb's own rotation is the evaluation's to measure).
    """

    DONE = int(BulbPhase.DONE)

    def __init__(self, num_envs: int, geometry: TrainingArmConfig, config: LightbulbConfig = LightbulbConfig()):
        super().__init__(num_envs, geometry)
        self.bulb = config
        self.strokes = np.zeros(self.num_envs, dtype=int)

    @property
    def lifting(self) -> np.ndarray:
        return self.phase == BulbPhase.ROTATE

    def reset(self, env_ids, arm_input: ArmInput) -> None:
        super().reset(env_ids, arm_input)
        self.strokes[self._env_ids(env_ids)] = 0

    def act(self, arm_input: ArmInput) -> ArmCommand:
        self._check(arm_input)
        B, g, c = BulbPhase, self.config, self.bulb
        grasp = self._update_engage(arm_input)
        axis = arm_input.object_estimate[:, :2]
        t, s, ph = self._in_phase(arm_input), arm_input.score, self.phase
        turned = yaw_about(grasp, axis, np.full(self.num_envs, c.angle))
        heading_err = np.abs(np.angle(np.exp(1j * (_yaw(arm_input.palm_pose[:, 3:]) - _yaw(turned[:, 3:])))))
        above = grasp.copy()
        above[:, 2] += c.clearance
        self._enter(self.engaged & (ph == B.REACH), B.WAIT, arm_input)
        self._enter((ph == B.WAIT) & (s > g.gamma_hi), B.ROTATE, arm_input)
        stroke_end = (ph == B.ROTATE) & ((t >= c.angle / c.rate) & (heading_err < c.angle_tol) | (t >= c.rotate_timeout_s))
        self.strokes += stroke_end
        self._enter(stroke_end, B.RELEASE, arm_input)
        self._enter((ph == B.RELEASE) & (t >= c.release_s), B.RETURN, arm_input)
        back = np.clip(c.angle - c.rate * t, 0.0, c.angle)
        self._enter((ph == B.RETURN) & (back <= 0) & _near(arm_input, above, c.arrive_tol), B.DESCEND, arm_input)
        self._enter((ph == B.DESCEND) & (_near(arm_input, grasp, g.engage_distance) | (t >= c.descend_timeout_s)),
                    np.where(self.strokes >= c.repetitions, B.DONE, B.WAIT), arm_input)
        ph, t = self.phase, self._in_phase(arm_input)
        angle = np.select([ph == B.ROTATE, ph == B.RELEASE, ph == B.RETURN],
                          [np.minimum(c.rate * t, c.angle), np.full(self.num_envs, c.angle),
                           np.clip(c.angle - c.rate * t, 0.0, c.angle)], 0.0)
        target = yaw_about(np.where(np.isin(ph, (B.RETURN, B.DONE))[:, None], above, grasp), axis, angle)
        engage = self.engaged & np.isin(ph, (B.WAIT, B.ROTATE))
        return ArmCommand(palm_target=target, engage=engage)
