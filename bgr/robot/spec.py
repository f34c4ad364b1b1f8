"""Typed robot description: an arm and a hand, each joint addressed by name, gains in SI units.

A `RobotSpec` is what every engine backend, controller and task reads about the robot. It is
built by `bgr.robot.loader.load_robot` from a robot YAML and is immutable afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from bgr.errors import BgrError

if TYPE_CHECKING:
    from bgr.control.synergy import SynergyBasis


class RobotSpecError(BgrError, ValueError):
    """A robot YAML or description is malformed; the message names the file and the field."""


@dataclass(frozen=True)
class FrameSpec:
    """A frame rigidly attached to a link: position (m) and rotation as a wxyz quaternion."""

    link: str
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class DescriptionPart:
    """One URDF (or .xacro) file; every part after the first is fixed to `parent_link` at pos/quat.

    `drop`: links of the file left out, each with everything below it (a gripper), and joints left out
    with their child link's subtree. `part`: the part YAML it came from (None for a bare file).
    """

    file: Path
    parent_link: str | None = None
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    drop: tuple[str, ...] = ()
    part: Path | None = None


@dataclass(frozen=True)
class WorkspaceSpec:
    """Where a robot works (its YAML's `workspace:`): the object spawn box on the table (world m) and
    the palm pose at home (world, wxyz; None: the task's, the default robot's palm at its home)."""

    spawn_x: tuple[float, float]
    spawn_y: tuple[float, float]
    palm_pos: tuple[float, float, float] | None = None
    palm_quat: tuple[float, float, float, float] | None = None


@dataclass(frozen=True)
class JointGroupSpec:
    """Joints of one group (arm or hand) in the robot's own order, with per-joint SI parameters.

    kp [N m/rad], kd [N m s/rad], effort [N m], armature [kg m^2], damping [N m s/rad],
    lower/upper [rad]: arrays of length len(joints), in the order of `joints`.
    """

    joints: tuple[str, ...]
    kp: np.ndarray
    kd: np.ndarray
    effort: np.ndarray
    armature: np.ndarray
    damping: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    @property
    def dof(self) -> int:
        return len(self.joints)


@dataclass(frozen=True)
class HandSpec:
    """The hand: its joints plus what the hand module and rewards need to know about it."""

    group: JointGroupSpec
    palm: FrameSpec
    contact_links: tuple[str, ...]        # links whose object contact is observed (teacher obs)
    contact_weights: np.ndarray           # coverage reward weight per contact link
    v_max: float                          # velocity-field speed limit, rad/s (Eq. 4)
    slow_down_distance: float             # d in Eq. 4, rad
    pregrasp: np.ndarray                  # splayed posture held while g_t = 0, rad
    synergy_file: Path | None = None      # .npz with `mean` (n,) and `basis` (k, n)
    close: np.ndarray | None = None       # closed posture of the scripted-closure baseline, rad
    synergy: "SynergyBasis | None" = None  # the basis read from synergy_file (Eq. 1 prior), hand joint order


@dataclass(frozen=True)
class RobotSpec:
    """An arm with a hand on its flange, mounted at `mount_pos`/`mount_quat` in the world."""

    name: str
    source: Path                          # the YAML this spec was read from
    description: tuple[DescriptionPart, ...]
    arm: JointGroupSpec
    hand: HandSpec
    arm_home: np.ndarray                  # rad, arm joint order
    base_link: str                        # root link of the arm chain
    flange_link: str                      # link the hand is fixed to
    mount_pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mount_quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    # Link pairs that never collide with each other (besides parent-child pairs), e.g. vendor
    # meshes whose convex hulls overlap at every posture. Every backend honours the same list.
    collision_exclude: tuple[tuple[str, str], ...] = ()
    # Arm trajectory limits for jerk-limited smoothing (bgr.control.trajectory), arm joint order:
    # rad/s (default: the URDF's <limit velocity>), rad/s^2, rad/s^3; None where the YAML gives none.
    arm_max_velocity: np.ndarray | None = None
    arm_max_acceleration: np.ndarray | None = None
    arm_max_jerk: np.ndarray | None = None
    workspace: WorkspaceSpec | None = None   # None: the task's default spawn box and palm pose
    extras: dict = field(default_factory=dict)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """All actuated joints, arm first then hand: the order of every q array in bgr."""
        return self.arm.joints + self.hand.group.joints

    @property
    def nq(self) -> int:
        return self.arm.dof + self.hand.group.dof

    @property
    def arm_slice(self) -> slice:
        return slice(0, self.arm.dof)

    @property
    def hand_slice(self) -> slice:
        return slice(self.arm.dof, self.nq)

    def stacked(self, name: str) -> np.ndarray:
        """A per-joint parameter (kp, kd, effort, ...) for all joints, arm then hand."""
        return np.concatenate([getattr(self.arm, name), getattr(self.hand.group, name)])

    @property
    def home(self) -> np.ndarray:
        """Full configuration at home: arm home, hand in its pre-grasp posture."""
        return np.concatenate([self.arm_home, self.hand.pregrasp])
