"""Robot descriptions: typed specs loaded from robot YAML files."""

from bgr.robot.spec import (
    DescriptionPart,
    FrameSpec,
    JointGroupSpec,
    HandSpec,
    RobotSpec,
    RobotSpecError,
)

__all__ = ["DescriptionPart", "FrameSpec", "JointGroupSpec", "HandSpec", "RobotSpec", "RobotSpecError"]
