"""The clocks the runtime's loops run on: the wall clock, or the robot's clock (the newest joint-state stamp).

With the robot's clock the hand and arm processes pace, stamp and judge everything (episode time,
message stamps, fault delays) in the time of the robot they control: the stamp of the newest
state the low-level loop published. For the sim driver that is simulation time, so the three
loops keep their trained rate ratio however slowly a loaded machine steps the physics; on the
real robot it is the driver's own clock, which is the wall clock. Its `sleep` polls until that
clock passes the deadline, and gives up (returns at once) when the run is over, the parent
process has gone, the wall-clock run limit has passed, or the clock has stopped advancing.
"""

from __future__ import annotations

import os
import time
from typing import Callable

from bgr.real.runtime.messages import DONE
from bgr.real.runtime.transport import Channel

CLOCKS = ("robot", "wall")


def lifeline(max_run_s: float, wall: Callable[[], float] = time.monotonic) -> Callable[[], bool]:
    """A predicate, true while the calling process's parent lives and `max_run_s` of wall time have not passed."""
    parent, end = os.getppid(), wall() + max_run_s
    return lambda: os.getppid() == parent and wall() <= end


class WallClock:
    """CLOCK_MONOTONIC, slept on with time.sleep; never halts by itself."""

    halted = False
    started = True

    def __init__(self, wall: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep):
        self.now, self.sleep = wall, sleep


class RobotClock:
    """The stamp of the newest message on the `state` channel (0.0 before the first), and a polling sleep on it.

    `halted` becomes true when the state says the run is DONE, when `alive()` turns false, or when
    the stamp has not advanced for `stall_s` of wall time after a first state was seen (the loop
    that publishes it is gone): a loop paced on this clock then ends instead of waiting forever.
    """

    EPS = 1e-9    # s: a deadline this close counts as reached (sums of float periods on a clock moving in steps)

    def __init__(self, state: Channel, alive: Callable[[], bool], stall_s: float = 5.0, poll_s: float = 0.0005,
                 max_sleep_s: float = 0.05,
                 wall: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep):
        self._state, self._alive, self.stall_s, self.poll_s, self.max_sleep_s = state, alive, stall_s, poll_s, max_sleep_s
        self._wall, self._sleep = wall, sleep
        self.stamp = 0.0
        self._seen_at: float | None = None      # wall time the stamp last advanced
        self._done = False
        self.wall_per_robot = 1.0               # wall seconds per robot second, averaged over the stamp's advances

    def now(self) -> float:
        msg = self._state.read()
        if msg is not None:
            self._done = self._done or bool(msg.flags & DONE)
            if self._seen_at is None or msg.stamp > self.stamp:
                wall = self._wall()
                if self._seen_at is not None:
                    ratio = (wall - self._seen_at) / (msg.stamp - self.stamp)
                    self.wall_per_robot += 0.2 * (min(max(ratio, 1.0), 100.0) - self.wall_per_robot)
                self.stamp, self._seen_at = msg.stamp, wall
        return self.stamp

    @property
    def started(self) -> bool:
        """A first state has been seen (before it, the clock reads 0.0 and waits for the low-level loop)."""
        return self._seen_at is not None

    @property
    def stalled(self) -> bool:
        return self._seen_at is not None and self._wall() - self._seen_at > self.stall_s

    @property
    def halted(self) -> bool:
        return self._done or self.stalled or not self._alive()

    def sleep(self, dt: float) -> None:
        """Until the clock has advanced by `dt` (or it halts). Each nap is half of what is left in robot time
        times the wall time a robot second has been taking (half: the estimate may be up to twice too long
        without oversleeping), at least `poll_s`, at most `max_sleep_s` (so that a halt is seen soon): a slow
        robot clock is not polled in a busy loop that would take the CPU from the loop stepping it."""
        until = self.now() + dt
        while True:
            left = until - self.now()
            if left <= self.EPS or self.halted:
                return
            self._sleep(min(max(0.5 * left * self.wall_per_robot, self.poll_s), self.max_sleep_s))
