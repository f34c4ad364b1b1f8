"""The paper's "no grasp score" baseline arm: lift a fixed delay after engaging, ignoring the score."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bgr.arm.fsm import Phase, ReachEngageArm, ReachLiftConfig
from bgr.arm.interface import ArmInput


@dataclass(frozen=True)
class TimerArmConfig(ReachLiftConfig):
    """ReachLiftConfig plus lift_delay: seconds from engaging to lifting."""

    lift_delay: float = 5.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.lift_delay >= 0:
            raise ValueError(f"TimerArmConfig.lift_delay: must be >= 0, got {self.lift_delay}")


class TimerArm(ReachEngageArm):
    """Same reach and engage as TrainingArm; LIFT once time - engage_time >= lift_delay, and stays lifted."""

    def __init__(self, num_envs: int, config: TimerArmConfig = TimerArmConfig()):
        if not isinstance(config, TimerArmConfig):
            raise TypeError(f"TimerArm(config): expected TimerArmConfig, got {type(config).__name__}")
        super().__init__(num_envs, config)

    def _decide_phase(self, arm_input: ArmInput) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            due = arm_input.time - self.engage_time >= self.config.lift_delay
        return np.where(due, int(Phase.LIFT), int(Phase.REACH))
