"""ROBOTIS HX5-D20 hand driver: DYNAMIXEL Protocol 2.0 through `dynamixel-sdk` (PortHandler, PacketHandler(2.0),
GroupSyncRead / GroupSyncWrite).

Each control period costs one sync read (present current, velocity, position of every finger
servo: addresses 126..135) and one sync write (goal position, 116). A status packet whose ERROR
byte has the alert bit set makes the driver read that servo's Hardware Error Status (70) and raise
`HardwareFault` with the named faults (overload, electrical shock, encoder, overheating, input
voltage). The SDK's GroupSyncRead drops each status packet's ERROR byte, so the driver sends the
sync read with it and collects the status packets itself with `PacketHandler.readRx`, which keeps it.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from bgr.real.driver import (CommandRejected, CommunicationError, Driver, DriverError, Fault, HardwareFault, JointCommand,
                             JointState, NotEnabledError)
from bgr.real.dynamixel.control_table import STATE_BLOCK, XM335, ControlTable, Units, hardware_faults
from bgr.real.dynamixel.protocol import ALERT_BIT, StatusError, signed, u32


@dataclass(frozen=True)
class Servo:
    """One finger servo: bus ID, the tick that reads as 0 rad, and +1/-1 for the joint's sense."""

    id: int
    zero_ticks: int = 2048
    direction: float = 1.0


def hx5_d20_servos() -> tuple[Servo, ...]:
    """The right HX5-D20's servo IDs in `finger_r_joint1..20` order.

    ROBOTIS's hand page lists the right hand's actuators as IDs 111..135, thumb joints 1-4 on
    111-114 and index joints 5-6 on 116-117: five IDs per finger, four used. The IDs of the later
    fingers follow that pattern (ring 126-129, ...); check them against the hand with a ping scan.
    """
    return tuple(Servo(111 + 5 * finger + k) for finger in range(5) for k in range(4))


@dataclass(frozen=True)
class DynamixelConfig:
    """Serial port and servos of one hand; `current_limit_a` (if set) goes to Current Limit (38) at enable."""

    port: str
    servos: tuple[Servo, ...] = field(default_factory=hx5_d20_servos)
    baudrate: int = 4_000_000              # the ROBOTIS Hand's default bus speed
    units: Units = Units()
    table: ControlTable = XM335
    current_limit_a: float | None = None
    torque_off_on_close: bool = True       # False keeps the grip when the process exits


class DynamixelHand(Driver):
    """The hand's finger servos as one driver, joints in `joint_names` order (one Servo each)."""

    def __init__(self, config: DynamixelConfig, joint_names: tuple[str, ...], *, sdk=None,
                 clock: Callable[[], float] = time.monotonic):
        if len(config.servos) != len(joint_names):
            raise ValueError(f"DynamixelConfig.servos: {len(config.servos)} servos for {len(joint_names)} joints")
        self.joint_names = tuple(joint_names)
        self.config = config
        self._sdk = sdk if sdk is not None else importlib.import_module("dynamixel_sdk")
        self._clock = clock
        self._enabled = False
        self._port = self._sdk.PortHandler(config.port)
        if not self._port.openPort():
            raise CommunicationError(f"dynamixel: cannot open {config.port}")
        if not self._port.setBaudRate(config.baudrate):
            self._port.closePort()
            raise CommunicationError(f"dynamixel: {config.port} does not accept {config.baudrate} baud")
        self._ph = self._sdk.PacketHandler(2.0)
        self._ids = [s.id for s in config.servos]
        self._zero = np.array([s.zero_ticks for s in config.servos], dtype=np.float64)
        self._dir = np.array([s.direction for s in config.servos], dtype=np.float64)
        self._sync_read = self._sdk.GroupSyncRead(self._port, self._ph, *STATE_BLOCK)
        for dxl_id in self._ids:
            self._sync_read.addParam(dxl_id)
        self._sync_write = self._sdk.GroupSyncWrite(self._port, self._ph, config.table.goal_position.address, 4)
        self._tick_limits = np.zeros((2, len(self._ids)))
        self._open = True
        self._torque_touched = False       # enable() got as far as switching torque

    # ------------------------------------------------------------------ helpers
    def _name(self, i: int) -> str:
        return f"servo {self._ids[i]} ({self.joint_names[i]})"

    def _check(self, what: str, result: int, error: int = 0) -> None:
        if result != self._sdk.COMM_SUCCESS:
            raise CommunicationError(f"dynamixel {what}: {self._ph.getTxRxResult(result)}")
        number = error & ~ALERT_BIT
        if number:
            name = StatusError(number).name if number in StatusError._value2member_map_ else f"error {number}"
            raise CommandRejected(f"dynamixel {what}: {name} ({self._ph.getRxPacketError(number)})")

    def _rw(self, i: int, f, value: int | None = None) -> int:
        """Read (value None) or write one control-table field of servo i, checking the status packet."""
        dxl_id, ph, port = self._ids[i], self._ph, self._port
        if value is None:
            reader = {1: ph.read1ByteTxRx, 2: ph.read2ByteTxRx, 4: ph.read4ByteTxRx}[f.size]
            data, result, error = reader(port, dxl_id, f.address)
        else:
            writer = {1: ph.write1ByteTxRx, 2: ph.write2ByteTxRx, 4: ph.write4ByteTxRx}[f.size]
            data, (result, error) = value, writer(port, dxl_id, f.address, value)
        self._check(f"{'read' if value is None else 'write'} {f.address} of {self._name(i)}", result, error)
        return data

    def _hardware_faults(self, indices) -> tuple[Fault, ...]:
        faults = []
        for i in indices:
            status = self._rw(i, self.config.table.hardware_error_status)
            faults += [Fault(code, self.joint_names[i], f"servo {self._ids[i]}, status {status:#04x}")
                       for code in hardware_faults(status)]
        return tuple(faults)

    def _raise_faults(self, faults: tuple[Fault, ...]) -> None:
        raise HardwareFault("dynamixel hardware error: " + "; ".join(map(str, faults))
                            + " (the servo turned its torque off; reboot it to clear)", faults)

    # ---------------------------------------------------------------- interface
    def enable(self) -> None:
        """Ping every servo, refuse hardware errors, set the current limit, goal := present, torque on."""
        table = self.config.table
        for i in range(len(self._ids)):
            _, result, error = self._ph.ping(self._port, self._ids[i])
            self._check(f"ping {self._name(i)}", result, error)
        faults = self._hardware_faults(range(len(self._ids)))
        if faults:
            self._raise_faults(faults)
        self._torque_touched = True
        for i in range(len(self._ids)):
            self._rw(i, table.torque_enable, 0)
            if self.config.current_limit_a is not None:
                self._rw(i, table.current_limit, self.config.units.a_to_current(self.config.current_limit_a))
            self._tick_limits[0, i] = signed(u32(self._rw(i, table.min_position_limit)))
            self._tick_limits[1, i] = signed(u32(self._rw(i, table.max_position_limit)))
            self._rw(i, table.goal_position, int(self._rw(i, table.present_position)) & 0xFFFFFFFF)
            self._rw(i, table.torque_enable, 1)
        self._enabled = True

    def now(self) -> float:
        return self._clock()

    def read(self) -> JointState:
        """One sync read of present current, velocity and position; an alert bit raises HardwareFault."""
        address, length = STATE_BLOCK
        self._check("sync read", self._sync_read.txPacket())
        raw = np.zeros((3, len(self._ids)))
        alerts = []
        failure = None
        for i, dxl_id in enumerate(self._ids):     # drain every status packet before raising
            data, result, error = self._ph.readRx(self._port, dxl_id, length)
            if failure is None and (result != self._sdk.COMM_SUCCESS or error & ~ALERT_BIT):
                failure = (f"sync read from {self._name(i)}", result, error)
            if error & ALERT_BIT:
                alerts.append(i)
            if result == self._sdk.COMM_SUCCESS:
                block = bytes(data)
                t = self.config.table
                raw[0, i] = signed(block[t.present_current.address - address:][:2])
                raw[1, i] = signed(block[t.present_velocity.address - address:][:4])
                raw[2, i] = signed(block[t.present_position.address - address:][:4])
        stamp = self._clock()
        if failure is not None:
            self._check(*failure)
        if alerts:
            self._raise_faults(self._hardware_faults(alerts))
        units = self.config.units
        return JointState(
            position=units.ticks_to_rad(raw[2], self._zero, self._dir),
            velocity=units.velocity_to_rad_s(raw[1], self._dir),
            current=units.current_to_a(raw[0], self._dir),
            stamp=stamp,
        )

    def write(self, command: JointCommand) -> None:
        """One sync write of goal positions (ticks clipped to each servo's position limits); velocity is ignored."""
        if not self._enabled:
            raise NotEnabledError("dynamixel: write before enable()")
        q, _ = self._check_command(command)
        ticks = self.config.units.rad_to_ticks(q, self._zero, self._dir)
        ticks = np.clip(ticks, self._tick_limits[0], self._tick_limits[1]).astype(np.int64)
        self._sync_write.clearParam()
        for dxl_id, tick in zip(self._ids, ticks):
            self._sync_write.addParam(dxl_id, list(u32(int(tick))))
        self._check("sync write", self._sync_write.txPacket())

    def stop(self) -> None:
        """Hold the present position (torque stays on: a hand that stops keeps what it holds)."""
        if self._enabled:
            self.write(JointCommand(self.read().position))
        self._enabled = False

    def faults(self) -> tuple[Fault, ...]:
        return self._hardware_faults(range(len(self._ids)))

    def reboot(self) -> None:
        """REBOOT every servo with a hardware error (the only way to clear one); torque is off afterwards."""
        for i in range(len(self._ids)):
            if self._rw(i, self.config.table.hardware_error_status):
                result, error = self._ph.reboot(self._port, self._ids[i])
                self._check(f"reboot {self._name(i)}", result, error)
        self._enabled = False

    def close(self) -> None:
        """Torque off on every servo (unless configured to keep the grip), then close the port; raises the
        first servo that could not be switched off, after trying them all."""
        if not self._open:
            return
        errors = []
        if self.config.torque_off_on_close and self._torque_touched:
            for i in range(len(self._ids)):
                try:
                    self._rw(i, self.config.table.torque_enable, 0)
                except DriverError as e:
                    errors.append(e)
        self._port.closePort()
        self._open = self._enabled = False
        if errors:
            raise errors[0]
