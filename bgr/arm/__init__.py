"""Arm modules behind the two-signal interface: palm target + engage out, grasp score in."""

from bgr.arm.fsm import (Phase, ReachEngageArm, ReachLiftConfig, TrainingArm, TrainingArmConfig,
                         next_phase)
from bgr.arm.interface import ArmCommand, ArmInput, ArmModule
from bgr.arm.timer import TimerArm, TimerArmConfig

__all__ = ["ArmCommand", "ArmInput", "ArmModule", "Phase", "ReachEngageArm", "ReachLiftConfig",
           "TimerArm", "TimerArmConfig", "TrainingArm", "TrainingArmConfig", "next_phase"]
