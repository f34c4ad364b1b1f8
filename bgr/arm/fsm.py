"""Training-time arm module (paper Sec. "Arm Module"): reach, engage, and a score-driven reach/lift FSM.

Reach: servo the palm to the object estimate plus a fixed offset, palm facing down; engage (g_t = 1)
once the palm is within engage_distance of that target, or where it stopped short of it (a guarded
move blocked by a tall object's top or, for a flat one, by the fingers on the table), then freeze
the target (a palm that kept tracking a lifting object would run away). Lift: the frozen reach pose raised to an absolute
height. The phase follows the grasp score with hysteresis and is reversible (lift -> reach).
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from bgr.arm.interface import ArmCommand, ArmInput, ArmModule
from bgr.fields import require_non_negative
from bgr.geometry import quat_normalize


class Phase(IntEnum):
    REACH = 0
    LIFT = 1


def next_phase(phase, score, lo: float, hi: float) -> np.ndarray:
    """Hysteresis rule: REACH where score < lo, LIFT where score > hi, else keep phase (N,) int."""
    if not lo < hi:
        raise ValueError(f"next_phase: need lo < hi, got lo={lo}, hi={hi}")
    phase = np.asarray(phase)
    score = np.asarray(score, dtype=float)
    if phase.shape != score.shape:
        raise ValueError(f"next_phase: phase {phase.shape} and score {score.shape} differ")
    return np.where(score < lo, int(Phase.REACH), np.where(score > hi, int(Phase.LIFT), phase)).astype(int)


@dataclass(frozen=True)
class ReachLiftConfig:
    """Reach and lift geometry shared by the training arm modules (SI units, world frame).

    reach_offset: palm target position relative to the object estimate (default: 6 cm above the
      object centre, i.e. just above the top of a 4-9 cm object); per-world values via
      `set_reach_offset`.
    palm_quat: fixed palm orientation (wxyz) while reaching and lifting; the default (0, 1, 0, 0),
      a half turn about world x, points the palm frame's +z down (palm facing the table when the
      robot's palm frame has its normal along +z).
    engage_distance: palm-to-reach-target distance (m) below which g_t becomes 1.
    stall_distance, stall_speed, stall_time: engage also where the palm, within stall_distance (m) of
      the target, has moved slower than stall_speed (m/s) for stall_time (s): it is blocked by contact
      and would never reach engage_distance (the target is then frozen where the palm stopped);
      stall_distance 0 turns this off.
    table_z, h_lift: the lift goal is the frozen reach pose with z = table_z + h_lift (absolute).
    approach_height: 0 (training) reaches straight for the reach target; > 0 first reaches the point
      this far (m) above it, then descends vertically from there once the palm is within
      engage_distance of it (neither engage rule counts before): for a Ruckig-smoothed arm, whose palm
      lags the command and leaves its straight path, so that only a short vertical move ends low.
    """

    reach_offset: tuple[float, float, float] = (0.0, 0.0, 0.06)
    palm_quat: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 0.0)
    engage_distance: float = 0.02
    stall_distance: float = 0.08
    stall_speed: float = 0.01
    stall_time: float = 0.3
    table_z: float = 0.0
    h_lift: float = 0.2
    approach_height: float = 0.0

    def __post_init__(self) -> None:
        if np.shape(self.reach_offset) != (3,):
            raise ValueError(f"{type(self).__name__}.reach_offset: expected 3 numbers, got {self.reach_offset}")
        if np.shape(self.palm_quat) != (4,) or np.linalg.norm(self.palm_quat) < 1e-9:
            raise ValueError(f"{type(self).__name__}.palm_quat: expected a nonzero wxyz quaternion, "
                             f"got {self.palm_quat}")
        if not self.engage_distance > 0:
            raise ValueError(f"{type(self).__name__}.engage_distance: must be > 0, got {self.engage_distance}")
        require_non_negative(self, "stall_distance", "stall_speed", "stall_time", "approach_height")
        if not self.h_lift > 0:
            raise ValueError(f"{type(self).__name__}.h_lift: must be > 0, got {self.h_lift}")


@dataclass(frozen=True)
class TrainingArmConfig(ReachLiftConfig):
    """ReachLiftConfig plus the score thresholds of the hysteresis (gamma_lo < gamma_hi)."""

    gamma_lo: float = 0.4
    gamma_hi: float = 0.6

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0.0 <= self.gamma_lo < self.gamma_hi <= 1.0:
            raise ValueError(f"TrainingArmConfig: need 0 <= gamma_lo < gamma_hi <= 1, "
                             f"got {self.gamma_lo}, {self.gamma_hi}")


class ReachEngageArm(ArmModule):
    """Reach-and-engage logic shared by TrainingArm and TimerArm; subclasses decide the phase."""

    def __init__(self, num_envs: int, config: ReachLiftConfig):
        super().__init__(num_envs)
        self.config = config
        N = self.num_envs
        self._palm_quat = quat_normalize(np.asarray(config.palm_quat, dtype=float))
        self.reach_offset = np.tile(np.asarray(config.reach_offset, dtype=float), (N, 1))
        self.engaged = np.zeros(N, dtype=bool)
        self.engage_time = np.full(N, np.nan)
        self.frozen_target = np.full((N, 7), np.nan)
        self.phase = np.full(N, int(Phase.REACH))
        self.prev_palm = np.full((N, 3), np.nan)       # the palm position and time of the previous act
        self.prev_time = np.full(N, np.nan)
        self.stopped_since = np.full(N, np.nan)        # when the palm stopped short of the target
        self.approached = np.zeros(N, dtype=bool)      # the palm has been above the target (approach_height > 0)

    def set_reach_offset(self, env_ids, offset) -> None:
        """Per-world reach offsets (palm-offset randomisation): offset (len(env_ids), 3) or (3,)."""
        ids = self._env_ids(env_ids)
        off = np.asarray(offset, dtype=float)
        if off.shape not in ((3,), (len(ids), 3)):
            raise ValueError(f"set_reach_offset(offset): expected (3,) or ({len(ids)}, 3), got {off.shape}")
        self.reach_offset[ids] = off

    def reset(self, env_ids, arm_input: ArmInput) -> None:
        """New episode in env_ids: not engaged, REACH, no frozen target."""
        self._check(arm_input)
        ids = self._env_ids(env_ids)
        self.engaged[ids] = False
        self.engage_time[ids] = np.nan
        self.frozen_target[ids] = np.nan
        self.phase[ids] = int(Phase.REACH)
        self.prev_palm[ids], self.prev_time[ids], self.stopped_since[ids] = np.nan, np.nan, np.nan
        self.approached[ids] = False

    def live_reach_target(self, arm_input: ArmInput) -> np.ndarray:
        """(N, 7) object estimate + reach offset, fixed palm orientation."""
        pos = arm_input.object_estimate + self.reach_offset
        return np.concatenate([pos, np.broadcast_to(self._palm_quat, (self.num_envs, 4))], axis=1)

    def _update_engage(self, arm_input: ArmInput) -> np.ndarray:
        """Engage (and freeze the target) where the palm reached it; returns the reach pose (N, 7)."""
        live = self.live_reach_target(arm_input)
        palm, t = arm_input.palm_pose[:, :3], arm_input.time
        if self.config.approach_height > 0:
            return self._approach_then_engage(live, palm, t)
        dist = np.linalg.norm(palm - live[:, :3], axis=1)
        stalled = self._stalled(palm, t, dist)
        reached = ~self.engaged & (dist < self.config.engage_distance)
        blocked = ~self.engaged & ~reached & stalled
        return self._engage(reached, blocked, live, palm, t)

    def _approach_then_engage(self, live: np.ndarray, palm: np.ndarray, t: np.ndarray) -> np.ndarray:
        """_update_engage with approach_height > 0: the point above the target first, then the engage rules."""
        above = live.copy()
        above[:, 2] += self.config.approach_height
        arrived = ~self.engaged & ~self.approached & \
            (np.linalg.norm(palm - above[:, :3], axis=1) < self.config.engage_distance)
        self.approached |= arrived
        dist = np.linalg.norm(palm - live[:, :3], axis=1)
        stalled = self._stalled(palm, t, dist) & ~arrived
        self.stopped_since[arrived] = np.nan           # a stop above the target is no stall at it
        reached = ~self.engaged & self.approached & (dist < self.config.engage_distance)
        blocked = ~self.engaged & self.approached & ~reached & stalled
        target = self._engage(reached, blocked, live, palm, t)
        return np.where((~self.engaged & ~self.approached)[:, None], above, target)

    def _engage(self, reached: np.ndarray, blocked: np.ndarray, live: np.ndarray, palm: np.ndarray,
                t: np.ndarray) -> np.ndarray:
        """Engage and freeze the target where reached (at the target) or blocked (where the palm stopped)."""
        self.engaged |= reached | blocked
        self.frozen_target[reached] = live[reached]
        self.frozen_target[blocked] = np.concatenate([palm[blocked], live[blocked, 3:]], axis=1)
        self.engage_time[reached | blocked] = t[reached | blocked]
        return np.where(self.engaged[:, None], self.frozen_target, live)

    def _stalled(self, palm: np.ndarray, t: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """Where the palm has stayed within stall_distance of the target, slower than stall_speed, for
        stall_time (N,) bool; updates the palm's previous position and the stop's start."""
        cfg = self.config
        dt = t - self.prev_time
        with np.errstate(invalid="ignore", divide="ignore"):
            slow = (dt > 0) & (np.linalg.norm(palm - self.prev_palm, axis=1) < cfg.stall_speed * dt) \
                & (dist < cfg.stall_distance)
        self.stopped_since = np.where(slow, np.where(np.isnan(self.stopped_since), self.prev_time,
                                                     self.stopped_since), np.nan)
        self.prev_palm, self.prev_time = palm.copy(), np.asarray(t, dtype=float).copy()
        return slow & (t - self.stopped_since >= cfg.stall_time - 1e-9)

    def lift_target(self, reach_pose: np.ndarray) -> np.ndarray:
        """The reach pose with its z set to table_z + h_lift."""
        lift = reach_pose.copy()
        lift[:, 2] = self.config.table_z + self.config.h_lift
        return lift

    @abstractmethod
    def _decide_phase(self, arm_input: ArmInput) -> np.ndarray:
        """Phase (N,) int for this step (applied only to engaged worlds)."""

    def act(self, arm_input: ArmInput) -> ArmCommand:
        """Engage update, then phase (never LIFT before engaging), then the palm target of that phase."""
        self._check(arm_input)
        reach = self._update_engage(arm_input)
        self.phase = np.where(self.engaged, self._decide_phase(arm_input), int(Phase.REACH)).astype(int)
        target = np.where((self.phase == Phase.LIFT)[:, None], self.lift_target(reach), reach)
        return ArmCommand(palm_target=target, engage=self.engaged.copy())


class TrainingArm(ReachEngageArm):
    """The paper's training-time arm: the grasp score selects reach/lift through next_phase."""

    def __init__(self, num_envs: int, config: TrainingArmConfig = TrainingArmConfig()):
        if not isinstance(config, TrainingArmConfig):
            raise TypeError(f"TrainingArm(config): expected TrainingArmConfig, got {type(config).__name__}")
        super().__init__(num_envs, config)

    def _decide_phase(self, arm_input: ArmInput) -> np.ndarray:
        return next_phase(self.phase, arm_input.score, self.config.gamma_lo, self.config.gamma_hi)
