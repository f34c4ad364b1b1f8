"""Pure controllers of the paper: velocity field (Eq. 4), bounded twist, DLS IK, PD (Eq. 5), synergy (Eq. 1)."""

from bgr.control.ik import arm_command_sequence, clip_velocity, dls_ik
from bgr.control.lowlevel import LowLevelConfig, LowLevelController, arm_joint_velocity
from bgr.control.pd import pd_torque
from bgr.control.synergy import SynergyBasis, fit_pca, project
from bgr.control.twist import bounded_twist, pose_error
from bgr.control.velocity_field import command_rate, integrate_command

__all__ = ["LowLevelConfig", "LowLevelController", "SynergyBasis", "arm_command_sequence", "arm_joint_velocity",
           "bounded_twist", "clip_velocity", "command_rate", "dls_ik", "fit_pca", "integrate_command",
           "pd_torque", "pose_error", "project"]
