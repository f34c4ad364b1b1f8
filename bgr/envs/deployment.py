"""Deployment options of the grasp-and-lift env: arm controller (DLS or QP), Ruckig smoothing, obstacles, socket.

`Deployment()` is the training setup (DLS, no smoothing, table only) and leaves every number of the
trained task untouched; the evaluation of deployment arm modules turns the rest on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from bgr.control.collision import Box, Plane, arm_capsules
from bgr.control.trajectory import ArmMotionLimits, JointSmoother
from bgr.scene import BoxObstacleSpec, SocketSpec

if TYPE_CHECKING:    # osqp is imported only when the QP arm is chosen
    from bgr.control.qp_arm import QPArmController

ARM_CONTROLLERS = ("dls", "qp")
QP_DAMPING = 0.05 ** 2      # the DLS lambda squared: without active constraints the QP answers what DLS does


def obstacle_primitives(specs: tuple[BoxObstacleSpec, ...], poses: np.ndarray, table_z: float) -> list:
    """The QP arm's collision primitives: one Box per obstacle at its per-world position (poses (N, K, 7)), and the
    table plane. Orientations are the specs' (obstacles are moved, not turned)."""

    boxes = [Box(poses[:, k, :3].copy(), np.asarray(o.half_extents, dtype=float), tuple(o.quat))
             for k, o in enumerate(specs)]
    return [*boxes, Plane(float(table_z))]


@dataclass(frozen=True)
class Deployment:
    """arm_controller: "dls" (training) or "qp" (joint, velocity and collision constraints: the arm's
    capsules against the obstacles and the table); smooth_arm: Ruckig-smooth the arm's joint commands
    (robot YAML arm.max_velocity / max_acceleration / max_jerk); obstacles, socket: SceneSpec additions;
    relax_on_release: when the arm lets go (engage 1 -> 0), the hand's command restarts at the measured hand
    posture (LowLevelController.relax_hand), so the grip force goes at once and no finger flicks the object
    (pick-and-place sets objects down with it)."""

    arm_controller: str = "dls"
    smooth_arm: bool = False
    obstacles: tuple[BoxObstacleSpec, ...] = ()
    socket: SocketSpec | None = None
    relax_on_release: bool = False

    def __post_init__(self) -> None:
        if self.arm_controller not in ARM_CONTROLLERS:
            raise ValueError(f"Deployment.arm_controller: expected one of {ARM_CONTROLLERS}, got {self.arm_controller!r}")
        object.__setattr__(self, "obstacles", tuple(self.obstacles))

    def qp_arm(self, robot, chain, num_envs: int, ll_config, qd_max: float, table_z: float,
               obstacles: tuple[BoxObstacleSpec, ...]) -> "QPArmController | None":
        """The QP arm of this deployment (None for DLS): robot capsules, the scene's obstacles and the table."""
        if self.arm_controller != "qp":
            return None
        from bgr.control.qp_arm import QPArmConfig, QPArmController   # optional: osqp, only for the QP arm

        poses = np.tile(np.array([[*o.center, *o.quat] for o in obstacles]).reshape(1, -1, 7), (num_envs, 1, 1))
        return QPArmController(chain, num_envs, robot.arm.lower, robot.arm.upper, qd_max,
                               ll_config.dt * ll_config.nstep, home=robot.arm_home,
                               capsules=arm_capsules(robot, chain),
                               obstacles=obstacle_primitives(obstacles, poses, table_z),
                               config=QPArmConfig(damping=QP_DAMPING))

    def smoother(self, robot, num_envs: int, dt: float) -> "JointSmoother | None":
        """The Ruckig smoother of the arm commands, stepped every physics step (None without smoothing)."""
        if not self.smooth_arm:
            return None

        return JointSmoother(ArmMotionLimits.from_spec(robot), num_envs, dt, synchronized=False)
