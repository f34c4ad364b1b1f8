"""The robot clock of the hand and arm processes, on an explicit wall clock: a loop paced on it keeps its rate
in robot time whatever the robot's speed against the wall clock, and it never waits forever."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from bgr.real.runtime.clock import RobotClock
from bgr.real.runtime.config import RuntimeConfig
from bgr.real.runtime.messages import DONE
from bgr.real.sim import Pacer

PERIOD = 0.004          # the low-level loop's period: the robot clock moves in these steps


class SlowRobot:
    """Wall time advanced by sleep; a state channel whose stamp is robot time running at `rate` x wall time,
    published once per low-level period (so it moves in steps of PERIOD)."""

    def __init__(self, rate: float, start_after: float = 0.0):
        self.wall, self.rate, self.start_after = 0.0, rate, start_after
        self.flags, self.frozen_at, self.naps = 0, None, 0

    def sleep(self, dt):
        assert dt > 0
        self.wall += dt
        self.naps += 1

    def read(self):
        t = self.wall if self.frozen_at is None else min(self.wall, self.frozen_at)
        if t < self.start_after:
            return None
        robot = math.floor((t - self.start_after) * self.rate / PERIOD + 1e-9) * PERIOD
        return SimpleNamespace(stamp=robot, flags=self.flags)


def clock_of(robot: SlowRobot, alive=lambda: True, stall_s=5.0) -> RobotClock:
    return RobotClock(robot, alive, stall_s=stall_s, wall=lambda: robot.wall, sleep=robot.sleep)


@pytest.mark.parametrize("rate", [1.0, 1 / 3])
def test_a_loop_paced_on_the_robot_clock_keeps_its_rate_in_robot_time(rate):
    """Deadlines k x 5 ms of robot time on a clock that moves in 4 ms steps: the k-th tick comes at the first
    step at or after its deadline, ceil(5 k / 4) x 4 ms, at 1/3 real time as at full speed."""
    robot = SlowRobot(rate, start_after=0.7)               # the low-level loop starts 0.7 s after this one
    clock = clock_of(robot)
    pacer = Pacer(0.005, clock.now, clock.sleep)
    ticks = []
    for _ in range(400):
        ticks.append(clock.now())
        pacer.wait()
    expected = [0.0] + [math.ceil(round(0.005 * k / PERIOD, 9)) * PERIOD for k in range(1, 400)]
    assert ticks == pytest.approx(expected, abs=1e-12)
    assert pacer.overruns == 0
    assert (ticks[-1] - ticks[0]) / (len(ticks) - 1) == pytest.approx(0.005, rel=0.01)
    assert robot.wall == pytest.approx(0.7 + ticks[-1] / rate + 0.005 / rate, abs=PERIOD / rate + 1e-3)
    assert clock.wall_per_robot == pytest.approx(1 / rate, rel=0.15)     # seen up to a nap late
    # naps scaled by the measured wall time per robot second: a few per tick, not a busy poll at poll_s
    assert (robot.naps - 0.7 / clock.max_sleep_s) / len(ticks) < 6


def test_the_robot_clock_halts_when_the_run_is_done_the_parent_is_gone_or_the_clock_stalls():
    robot = SlowRobot(1.0)
    clock = clock_of(robot)
    clock.sleep(0.1)
    assert clock.now() == pytest.approx(0.1) and not clock.halted
    robot.flags = DONE                                     # the low-level loop has finished: return at once
    wall = robot.wall
    clock.sleep(10.0)
    assert clock.halted and robot.wall == wall

    robot = SlowRobot(1.0)
    alive = {"ok": True}
    clock = clock_of(robot, alive=lambda: alive["ok"])
    clock.sleep(0.05)
    alive["ok"] = False                                    # parent gone or wall-clock max_run_s passed
    wall = robot.wall
    clock.sleep(10.0)
    assert clock.halted and robot.wall - wall < 0.01

    robot = SlowRobot(1.0)
    clock = clock_of(robot, stall_s=2.0)
    clock.sleep(0.2)
    robot.frozen_at = robot.wall                           # the publisher stops: no new stamp
    clock.sleep(10.0)                                      # gives up after stall_s of wall time
    assert clock.stalled and clock.halted
    assert robot.wall - robot.frozen_at == pytest.approx(2.0, abs=0.06)   # checked every max_sleep_s


def test_no_state_yet_is_no_stall():
    """Before the low-level loop publishes, the clock waits (bounded by `alive`), it does not give up."""
    robot = SlowRobot(1.0, start_after=30.0)
    clock = clock_of(robot, stall_s=2.0)
    assert not clock.started
    clock.sleep(0.004)
    assert robot.wall >= 30.0 and not clock.halted and clock.started


def test_runtime_config_clock_is_checked():
    assert RuntimeConfig("r", "c", "o").clock == "robot"
    with pytest.raises(ValueError, match="clock"):
        RuntimeConfig("r", "c", "o", clock="sim")
