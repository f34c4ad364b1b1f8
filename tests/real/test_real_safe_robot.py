"""The full robot behind the safety layer: the Flexiv stand-in and the emulated HX5-D20 bus as one
CompositeDriver under SafeRobot, with a hand servo fault in the middle of an arm motion."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

pytest.importorskip("dynamixel_sdk")

from bgr.real.composite import CompositeDriver  # noqa: E402
from bgr.real.dynamixel import DynamixelConfig, DynamixelHand, hx5_d20_servos  # noqa: E402
from bgr.real.dynamixel.control_table import HardwareError  # noqa: E402
from bgr.real.emulators.dynamixel_bus import EmulatedBus, EmulatedServo  # noqa: E402
from bgr.real.emulators.flexiv_rdk import FlexivRDK  # noqa: E402
from bgr.real.flexiv import FlexivArm, FlexivConfig  # noqa: E402
from bgr.real.safety import GroupCommand, InterventionLog, SafeRobot, SafetyConfig, SafetyLayer  # noqa: E402

DT = 0.001


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now

    def sleep(self, dt):
        self.now += max(dt, 0.0)


@pytest.fixture(scope="module")
def spec():
    from bgr.robot.loader import load_robot

    return load_robot("default")


def test_hand_fault_mid_motion_stops_the_arm_and_keeps_the_grip(spec):
    clock = Clock()
    rdk = FlexivRDK(clock, q0=spec.arm_home)
    with EmulatedBus([EmulatedServo(s.id) for s in hx5_d20_servos()]) as bus:
        arm = FlexivArm(FlexivConfig("Rizon4-123456"), spec.arm.joints, rdk=rdk, clock=clock, sleep=clock.sleep)
        hand = DynamixelHand(DynamixelConfig(bus.port, torque_off_on_close=False), spec.hand.group.joints, clock=clock)
        stream = io.StringIO()
        a_max = 2.0
        layer = SafetyLayer(spec, SafetyConfig(period_s=DT, arm_deceleration_rad_s2=a_max, torque_limit=False),
                            InterventionLog(stream))
        with CompositeDriver([arm, hand]) as robot:
            safe = SafeRobot(robot, layer, clock)
            start = safe.start().position
            t0 = clock.now                                    # after the brakes released
            v = np.full(7, 0.4)
            # a grip inside the YAML limits (a command past a limit is refused, not clipped: test_real_safety)
            grip = np.clip(start[spec.hand_slice] + 0.05, spec.hand.group.lower, spec.hand.group.upper)
            commanded = []
            for k in range(1, 400):
                clock.sleep(DT)
                if k == 100:
                    bus.inject(hx5_d20_servos()[5].id, HardwareError.OVERLOAD)     # finger_r_joint6
                arm_target = start[spec.arm_slice] + v * k * DT
                safe.step(GroupCommand(arm_target, clock.now), GroupCommand(grip, clock.now))
                commanded.append(rdk.robots[0]._target.copy())
            commanded = np.array(commanded)
            servos, _, _ = bus.snapshot()
        causes = [json.loads(line) for line in stream.getvalue().splitlines()]
    fault = next(c for c in causes if c["cause"] == "driver_fault")
    assert "overload at finger_r_joint6" in fault["detail"] and fault["stamp"] == pytest.approx(t0 + 0.100)
    assert layer.latched == "driver_fault" and layer.stopped
    # what the arm was sent: moving at v, then (from the last command before the fault, k = 99) a stop
    # within the deceleration bound, then at rest after v T / 2 more
    accel = np.diff(commanded, n=2, axis=0) / DT**2
    assert np.abs(accel).max() <= a_max * (1 + 1e-6)
    assert np.abs(np.diff(commanded[-50:], axis=0)).max() == 0.0
    np.testing.assert_allclose(commanded[-1], commanded[98] + v * (0.4 / a_max) / 2, atol=1e-9)
    # the healthy finger servos still hold the grip command, within the YAML limits (2048 ticks = 0 rad)
    grip_ticks = np.round(2048 + grip * 4096 / (2 * np.pi)).astype(int)
    goals = [servos[s.id].get(servos[s.id].table.goal_position) for s in hx5_d20_servos()]
    assert [g for i, g in enumerate(goals) if i != 5] == [t for i, t in enumerate(grip_ticks) if i != 5]


def test_safe_robot_refuses_a_driver_with_other_joints(spec):
    clock = Clock()
    arm = FlexivArm(FlexivConfig("Rizon4-123456"), spec.arm.joints, rdk=FlexivRDK(clock), clock=clock)
    with pytest.raises(ValueError, match="joints"):
        SafeRobot(arm, SafetyLayer(spec), clock)
