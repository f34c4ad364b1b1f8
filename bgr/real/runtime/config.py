"""Typed configuration handed to each runtime process (picklable: it crosses the spawn boundary)."""

from __future__ import annotations

from dataclasses import dataclass, field

from bgr.real.runtime.clock import CLOCKS
from bgr.real.runtime.faults import FaultPlan
from bgr.tasks.grasp_lift.evaluation import EvalProtocol
from bgr.tasks.grasp_lift import GraspLiftConfig
from bgr.scene import TableSpec

HAND_PERIOD_S = 1.0 / 11.9       # the paper's hand policy rate (one policy step of 21 x 4 ms)
ARM_PERIOD_S = 1.0 / 200.0
SIM_PERIOD_S = 0.004             # the sim driver's control period (one physics step); 1 ms on the real robot


def table_z() -> float:
    """Height of the table top the scene builds (bgr.scene.TableSpec), m."""

    return float(TableSpec().top_center[2])


@dataclass(frozen=True)
class EpisodeSpec:
    """One planned episode: which object (index into the scene, scale) where, and what the arm aims at."""

    episode: int
    object_index: int
    object_name: str
    object_scale: float
    mass: float
    friction: float
    pose: tuple[float, ...]            # (7,) object pose at rest
    z_rest: float
    estimate: tuple[float, float, float]
    reach_offset: tuple[float, float, float]
    goal: tuple[float, float, float]


@dataclass(frozen=True)
class RealRobotConfig:
    """How to reach the real robot: the Flexiv arm's serial number and the hand's serial port."""

    flexiv_serial: str
    dynamixel_port: str
    flexiv_realtime: bool = True


@dataclass(frozen=True)
class StartupConfig:
    """The start-up move to home: a fraction of the YAML's arm limits, hand limits, and its bounds."""

    arm_speed_fraction: float = 0.2
    hand_velocity_rad_s: float = 0.5
    hand_acceleration_rad_s2: float = 2.0
    hand_jerk_rad_s3: float = 20.0
    max_duration_s: float = 30.0       # refuse a start-up move longer than this
    settle_s: float = 1.0              # after the move the robot must be within tolerance in this time
    tolerance_rad: float = 0.02


@dataclass(frozen=True)
class RuntimeConfig:
    """Everything the three processes need: robot, checkpoint, transport, rates, episodes, faults, outputs."""

    robot: str                                  # robot YAML path
    checkpoint: str                             # student checkpoint path
    out: str                                    # run folder (record, logs, timing)
    driver: str = "sim"                         # "sim" | "real"
    backend: str = "mujoco"
    objects: str = "default"
    task: GraspLiftConfig = GraspLiftConfig()
    protocol: EvalProtocol = EvalProtocol()
    episodes: tuple[EpisodeSpec, ...] = ()
    transport: str = "shm"
    prefix: str = "bgr"
    hand_period_s: float = HAND_PERIOD_S
    arm_period_s: float = ARM_PERIOD_S
    lowlevel_period_s: float = SIM_PERIOD_S
    fault: FaultPlan = FaultPlan()
    startup: StartupConfig = StartupConfig()
    sim_start_q: tuple[float, ...] | None = None   # sim only: where the robot starts (default: home)
    real: RealRobotConfig | None = None
    max_run_s: float = 3600.0                   # every process ends after this long (wall clock), whatever happens
    # What the loops pace, stamp and judge on (bgr.real.runtime.clock): "robot" = the joint-state stamps
    # (sim time with the sim driver, the driver's clock = wall clock on the real robot), "wall" = CLOCK_MONOTONIC.
    clock: str = "robot"
    clock_stall_s: float = 5.0                  # robot clock: a hand/arm loop ends if it stops advancing this long

    def __post_init__(self) -> None:
        if self.clock not in CLOCKS:
            raise ValueError(f"RuntimeConfig.clock: expected one of {CLOCKS}, got {self.clock!r}")

    def channel(self, topic: str) -> str:
        """The transport name of `topic` ("state", "arm", "hand", "control")."""
        return f"{self.prefix}_{topic}" if self.transport == "shm" else f"{self.prefix}/{topic}"
