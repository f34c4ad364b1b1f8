"""The grasp-and-lift task's configuration: timing, spawn area, reach geometry, reward weights, terminations.

One episode: the arm starts at home, the training arm module reaches to a palm offset above the
object's estimated position, engages the hand, and lifts when the grasp score says so (Sec. III).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from bgr.arm.fsm import TrainingArmConfig
from bgr.arm.timer import TimerArmConfig
from bgr.errors import UsageError
from bgr.geometry import quat_apply
from bgr.hand.module import STUDENT_OBS
from bgr.scene import SceneSpec
from bgr.tasks.grasp_lift.evaluation import EvalProtocol
from bgr.tasks.grasp_lift.randomization import Randomization


def parse_spawn(text: str) -> tuple[tuple[float, float], tuple[float, float]]:
    """`--spawn XMIN,XMAX,YMIN,YMAX` (world metres) -> (spawn_x, spawn_y) of GraspLiftConfig."""
    try:
        v = tuple(float(t) for t in str(text).split(","))
    except ValueError:
        v = ()
    if len(v) != 4 or not all(np.isfinite(v)) or v[0] >= v[1] or v[2] >= v[3]:
        raise UsageError(f"--spawn {text!r}: expected XMIN,XMAX,YMIN,YMAX in metres with XMIN < XMAX and YMIN < YMAX")
    return (v[0], v[1]), (v[2], v[3])


def with_workspace(cfg: "GraspLiftConfig", workspace) -> "GraspLiftConfig":
    """The task with a robot's own spawn box (its YAML's `workspace:`, a WorkspaceSpec; None: unchanged)."""
    if workspace is None:
        return cfg
    return replace(cfg, spawn_x=tuple(workspace.spawn_x), spawn_y=tuple(workspace.spawn_y))


@dataclass(frozen=True)
class GraspLiftConfig:
    """Everything that defines the task apart from the robot and the objects."""

    physics_steps_per_policy: int = 21          # 21 x 4 ms = 84 ms (11.9 Hz)
    episode_s: float = 10.0
    spawn_x: tuple[float, float] = (0.45, 0.60)   # object spawn box on the table, world metres
    spawn_y: tuple[float, float] = (-0.12, 0.12)
    # Palm target relative to the estimated top centre of the object, in the palm frame (x toward
    # the fingers, y away from the thumb, z the palm normal, pointing down): 6 cm back along the
    # fingers, so the object lies under the finger bases (HX5 flexion joints 6-9 cm ahead of the
    # palm centre) between the fingers and the down-swung thumb; 2.5 cm toward the little finger,
    # so the object sits on the thumb side, under the index and middle fingers that the thumb
    # opposes; palm face at the object's top. Tuned for the scripted closure (robots/default.yaml):
    # the palm 2 cm higher lost ~20 points of objects grasped.
    reach_offset: tuple[float, float, float] = (-0.06, 0.025, 0.0)
    # Palm orientation (wxyz) while reaching and lifting; None: the palm orientation at the robot's
    # home configuration (robot YAMLs put the palm facing down there).
    palm_quat: tuple[float, float, float, float] | None = None
    lift_height: float = 0.25                   # palm height above the table top in the lift phase (h_lift)
    # Rewards (times the control period).
    # Coverage is shaping: at 0.2 touching without lifting was a local optimum of the teacher (0 % success
    # after 0.4M frames; the deterministic policy kept 5-7 contacts and its score at 0.2, never lifting).
    coverage_weight: float = 0.05
    height_weight: float = 10.0
    hold_weight: float = 2.0
    height_cap: float = 0.15                    # z_max of the height term
    hold_tolerance: float = 0.05                # d_tol of the hold term
    fall_height: float = -0.05                  # object below table top by this much: terminated
    history: int = 5                            # H frames for the student observation
    beta: float = 0.5                           # synergy blending of Eq. 1
    randomization: Randomization = field(default_factory=Randomization)
    student_obs: str = "q_cmd"                  # student observation mode, one of STUDENT_OBS

    def __post_init__(self) -> None:
        if self.student_obs not in STUDENT_OBS:
            raise ValueError(f"GraspLiftConfig.student_obs: expected one of {STUDENT_OBS}, got {self.student_obs!r}")
        if int(self.physics_steps_per_policy) != self.physics_steps_per_policy or self.physics_steps_per_policy < 1:
            raise ValueError(f"GraspLiftConfig.physics_steps_per_policy: expected a positive integer, "
                             f"got {self.physics_steps_per_policy!r}")

    def lift_z(self, table_z: float) -> float:
        """Absolute palm height of the lift phase."""
        return table_z + self.lift_height

    def arm_config(self, table_z: float, palm_quat, **overrides):
        """Reach/lift geometry of this task as an arm-module config (TrainingArmConfig, or TimerArmConfig
        when `lift_delay` is given)."""

        cls = TimerArmConfig if "lift_delay" in overrides else TrainingArmConfig
        offset = quat_apply(np.asarray(palm_quat, dtype=float), np.asarray(self.reach_offset, dtype=float))
        return cls(reach_offset=tuple(offset), palm_quat=tuple(palm_quat), table_z=table_z,
                   h_lift=self.lift_z(table_z) - table_z, **overrides)

    def policy_dt(self, scene: SceneSpec) -> float:
        return self.physics_steps_per_policy * scene.physics.dt

    def max_policy_steps(self, scene: SceneSpec) -> int:
        return int(round(self.episode_s / self.policy_dt(scene)))


def evaluation_config(protocol: EvalProtocol) -> GraspLiftConfig:
    """The training task with the protocol's window, nominal objects and random object yaw."""
    r = replace(Randomization.none(), object_yaw=(-np.pi, np.pi))
    return replace(GraspLiftConfig(), episode_s=protocol.window_s, randomization=r)
