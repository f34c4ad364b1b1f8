"""The one small interface every robot driver implements: state in, joint commands out, faults named.

A driver owns one piece of hardware (or a simulated stand-in) and speaks SI units in the robot
spec's joint order. It does no safety filtering of its own beyond what the device does: commands
reach it through `bgr.real.safety` (the layer between any controller and every driver).
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from enum import Enum

import numpy as np


class DriverError(RuntimeError):
    """Base of every error a driver raises; the message names the device and what went wrong."""


class CommunicationError(DriverError):
    """The device did not answer, or answered with a corrupt or unexpected packet."""


class NotEnabledError(DriverError):
    """A command was written before `enable()` succeeded (or after `stop()`/`close()`)."""


class EnableError(DriverError):
    """`enable()` could not bring the device into its commandable state (fault not cleared, timeout)."""


class CommandRejected(DriverError):
    """The device refused a command (wrong mode, bad size, real-time deadline missed, ...)."""


class HardwareFault(DriverError):
    """The device reports a hardware fault; `faults` lists each one by name."""

    def __init__(self, message: str, faults: tuple["Fault", ...]):
        super().__init__(message)
        self.faults = faults


class FaultCode(str, Enum):
    """Named faults, shared by all drivers so the safety layer and logs need no device knowledge."""

    # Dynamixel hardware error status bits (Protocol 2.0 X-series control table, address 70)
    INPUT_VOLTAGE = "input_voltage"
    OVERHEATING = "overheating"
    MOTOR_ENCODER = "motor_encoder"
    ELECTRICAL_SHOCK = "electrical_shock"
    OVERLOAD = "overload"
    # Arm controller (Flexiv RDK) faults and states that forbid motion
    ROBOT_FAULT = "robot_fault"
    ESTOP_PRESSED = "estop_pressed"
    TIMELINESS = "timeliness_failure"
    # Simulation
    PHYSICS_FAULT = "physics_fault"


@dataclass(frozen=True)
class Fault:
    """One fault: what (`code`), where (`joint`, None for the whole device) and the device's own words."""

    code: FaultCode
    joint: str | None = None
    detail: str = ""

    def __str__(self) -> str:
        where = f" at {self.joint}" if self.joint else ""
        return f"{self.code.value}{where}" + (f" ({self.detail})" if self.detail else "")


@dataclass(frozen=True)
class JointState:
    """Measured joint state, arrays in the driver's `joint_names` order.

    position [rad], velocity [rad/s]; effort [N m] where the device measures joint torque and
    current [A] where it measures motor current (None where it measures neither). `stamp` [s] is
    the time of the reading on the driver's clock.
    """

    position: np.ndarray
    velocity: np.ndarray
    stamp: float
    effort: np.ndarray | None = None
    current: np.ndarray | None = None


@dataclass(frozen=True)
class JointCommand:
    """A joint position target [rad] with an optional velocity feed-forward [rad/s], in `joint_names` order."""

    position: np.ndarray
    velocity: np.ndarray | None = None


class Driver(ABC):
    """One device: `enable`, then `read`/`write` every control period; `stop`, `faults`, `close`."""

    joint_names: tuple[str, ...]

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    def now(self) -> float:
        """The driver's clock, the one its `JointState.stamp`s are on (the robot's clock; CLOCK_MONOTONIC here)."""
        return time.monotonic()

    @abstractmethod
    def enable(self) -> None:
        """Bring the device into a state where it follows `write` (clear what may be cleared, power on)."""

    @abstractmethod
    def read(self) -> JointState:
        """The latest measured state."""

    @abstractmethod
    def write(self, command: JointCommand) -> None:
        """Send one joint command; raises NotEnabledError before `enable()`."""

    @abstractmethod
    def stop(self) -> None:
        """Bring the device to rest and hold there; later writes need a new `enable()`."""

    @abstractmethod
    def faults(self) -> tuple[Fault, ...]:
        """Faults the device reports now (empty when healthy)."""

    @abstractmethod
    def close(self) -> None:
        """Release the device (port, connection); safe to call twice."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _check_command(self, command: JointCommand) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity of `command` as float arrays of length dof (velocity zero when absent)."""
        q = np.asarray(command.position, dtype=np.float64).reshape(-1)
        qd = np.zeros_like(q) if command.velocity is None else np.asarray(command.velocity, np.float64).reshape(-1)
        if q.shape != (self.dof,) or qd.shape != (self.dof,):
            raise CommandRejected(
                f"{type(self).__name__}: expected {self.dof} joint values, got position {q.shape}, velocity {qd.shape}")
        return q, qd
