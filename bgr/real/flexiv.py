"""Flexiv Rizon 4 arm driver over the Flexiv RDK Python API (`flexivrdk` 2.1.0, extra `real`).

`flexivrdk` 2.1.0 offers both joint-position paths in Python: the real-time mode RT_JOINT_POSITION
with `StreamJointPosition` (position, velocity, acceleration every 1 ms; the RDK counts late
commands and raises once more than the timeliness-failure limit, default 2 %, of a 1 s window were
late) and the non-real-time mode NRT_JOINT_POSITION with `SendJointPosition` (discrete targets
with velocity and acceleration limits, smoothed by the robot's motion generator). The Python
module has no binding of the C++ RDK's Scheduler, so in real-time mode the 1 kHz loop is the
caller's (the low-level controller process); `realtime=False` selects the NRT mode for callers
that cannot keep 1 kHz. 2.1.0 names the power-on call `ServoOn` (1.x: `Enable`).

The RDK module is a parameter (`rdk=`), imported lazily when absent, so the driver can be built
against `bgr.real.emulators.flexiv_rdk.FlexivRDK` without the vendor library.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from bgr.real.driver import (CommandRejected, Driver, EnableError, Fault, FaultCode, JointCommand, JointState,
                             NotEnabledError)

RIZON4_JOINTS = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "joint7")


@dataclass(frozen=True)
class FlexivConfig:
    """How to reach and command the arm; dq_max/ddq_max bound the NRT motion generator (rad/s, rad/s^2)."""

    serial: str                                   # e.g. "Rizon4-123456"
    realtime: bool = True                         # RT_JOINT_POSITION at 1 kHz; False: NRT_JOINT_POSITION
    dq_max: float = 1.0
    ddq_max: float = 2.0
    operational_timeout_s: float = 30.0           # brake release takes a few seconds after ServoOn
    clear_fault_timeout_s: int = 30               # RDK: minor faults clear within 3 s, critical within 30 s
    timeliness_failure_limit_pct: float = 2.0     # RDK default
    poll_s: float = 0.05


class FlexivArm(Driver):
    """The Rizon's seven joints (ARM_1) behind the driver interface."""

    def __init__(self, config: FlexivConfig, joint_names: tuple[str, ...] = RIZON4_JOINTS, *, rdk=None,
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep):
        self.config = config
        self.joint_names = tuple(joint_names)
        self._rdk = rdk if rdk is not None else importlib.import_module("flexivrdk")
        self._clock, self._sleep = clock, sleep
        self._group = self._rdk.JointGroup.ARM_1
        self._enabled = False
        try:
            self._robot = self._rdk.Robot(config.serial)
        except (RuntimeError, ValueError) as e:
            raise EnableError(f"flexiv: cannot connect to {config.serial}: {e}") from e

    def enable(self) -> None:
        """Clear a fault, ServoOn, wait until operational, switch to the joint-position mode."""
        robot, cfg = self._robot, self.config
        if robot.fault() and not robot.ClearFault(cfg.clear_fault_timeout_s):
            raise EnableError(f"flexiv: fault not cleared within {cfg.clear_fault_timeout_s} s "
                              f"({robot.operational_status().name}): {self._last_event()}")
        try:
            robot.ServoOn()
        except RuntimeError as e:
            raise EnableError(f"flexiv: ServoOn refused: {e}") from e
        deadline = self._clock() + cfg.operational_timeout_s
        while not robot.operational():
            if self._clock() > deadline:
                raise EnableError(f"flexiv: not operational after {cfg.operational_timeout_s} s "
                                  f"({robot.operational_status().name})")
            self._sleep(cfg.poll_s)
        mode = self._rdk.Mode.RT_JOINT_POSITION if cfg.realtime else self._rdk.Mode.NRT_JOINT_POSITION
        try:
            robot.SwitchMode(mode)
            if cfg.realtime:
                robot.SetTimelinessFailureLimit(cfg.timeliness_failure_limit_pct)
        except (RuntimeError, ValueError) as e:
            raise EnableError(f"flexiv: SwitchMode({mode.name}) failed: {e}") from e
        self._enabled = True

    def now(self) -> float:
        return self._clock()

    def read(self) -> JointState:
        s = self._robot.states()[self._group]
        return JointState(position=np.asarray(s.q, dtype=np.float64), velocity=np.asarray(s.dq, dtype=np.float64),
                          effort=np.asarray(s.tau, dtype=np.float64), stamp=self._clock())

    def write(self, command: JointCommand) -> None:
        if not self._enabled:
            raise NotEnabledError("flexiv: write before enable()")
        q, qd = self._check_command(command)
        rdk, n = self._rdk, self.dof
        try:
            if self.config.realtime:
                self._robot.StreamJointPosition({self._group: rdk.RtJointPositionCmd(q.tolist(), qd.tolist(), [0.0] * n)})
            else:
                self._robot.SendJointPosition({self._group: rdk.NrtJointPositionCmd(
                    q.tolist(), qd.tolist(), [self.config.dq_max] * n, [self.config.ddq_max] * n)})
        except (RuntimeError, ValueError) as e:
            raise CommandRejected(f"flexiv: command refused: {e}") from e

    def stop(self) -> None:
        """`Robot.Stop()`: the robot decelerates to rest and switches to IDLE (blocking)."""
        self._enabled = False
        self._robot.Stop()

    def faults(self) -> tuple[Fault, ...]:
        robot = self._robot
        faults = []
        if not robot.estop_released():
            faults.append(Fault(FaultCode.ESTOP_PRESSED))
        if robot.fault():
            faults.append(Fault(FaultCode.ROBOT_FAULT, detail=f"{robot.operational_status().name}: {self._last_event()}"))
        if self.config.realtime and robot.reached_timeliness_failure_limit():
            faults.append(Fault(FaultCode.TIMELINESS, detail=f"> {self.config.timeliness_failure_limit_pct} % of "
                                                             "real-time commands late in the last second"))
        return tuple(faults)

    def close(self) -> None:
        if self._enabled:
            self.stop()

    def _last_event(self) -> str:
        events = self._robot.event_log()
        return events[-1].description if events else "no event logged"
