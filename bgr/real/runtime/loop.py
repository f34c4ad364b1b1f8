"""What every runtime process shares: open its channels, run a paced loop, write its timing on exit."""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from bgr.real.runtime.clock import RobotClock, WallClock
from bgr.real.runtime.config import RuntimeConfig
from bgr.real.runtime.messages import DONE, codecs
from bgr.real.runtime.rate import RateMonitor
from bgr.real.runtime.transport import Channel, open_channel
from bgr.real.sim import Pacer
from bgr.robot.loader import load_robot


def channels(cfg: RuntimeConfig, writes: tuple[str, ...], n_arm: int, n_hand: int) -> dict[str, Channel]:
    """Every topic, as a writer for those in `writes` and as a reader for the others (already created)."""
    c = codecs(n_arm, n_hand)
    return {t: open_channel(cfg.transport, cfg.channel(t), c[t], writer=t in writes) for t in c}


def robot_of(cfg: RuntimeConfig):
    return load_robot(cfg.robot)


@dataclass
class LoopMonitors:
    """A loop's periods on the wall clock and on the clock it stamps with (the same one with cfg.clock "wall")."""

    wall: RateMonitor
    robot: RateMonitor


def loop_clock(cfg: RuntimeConfig, state: Channel, alive: Callable[[], bool]) -> RobotClock | WallClock:
    """The clock a hand or arm process paces and stamps on: the robot's (cfg.clock "robot") or the wall clock."""
    return RobotClock(state, alive, cfg.clock_stall_s) if cfg.clock == "robot" else WallClock()


def run_paced(loop: str, period: float, body: Callable[[float], bool], clock: RobotClock | WallClock,
              alive: Callable[[], bool], ready=None, stamp: Callable[[], float] | None = None) -> LoopMonitors:
    """Signal `ready` (an Event), then call body(now) every `period` of `clock` until it returns False,
    `alive()` turns false or the clock halts. `now` is `stamp()` where given (the low-level loop: paced
    to wall time, stamping on the robot's clock), else the pacing clock's reading. Periods are recorded
    on both the wall clock and `now`'s clock, from the clock's first reading on (a robot clock: its first state)."""
    pacer = Pacer(period, clock.now, clock.sleep)
    mon = LoopMonitors(RateMonitor(loop, period), RateMonitor(loop, period))
    if ready is not None:
        ready.set()
    while True:
        now = stamp() if stamp is not None else clock.now()
        if clock.started:                # not the wait for the low-level loop's first state
            mon.wall.tick(time.monotonic())
            mon.robot.tick(now)
        if not body(now) or not alive() or clock.halted:
            break
        pacer.wait()
    mon.wall.overruns = mon.robot.overruns = pacer.overruns
    return mon


def run_done(state) -> bool:
    return state is not None and bool(state.flags & DONE)


def write_timing(cfg: RuntimeConfig, mon: LoopMonitors, extra: dict | None = None) -> None:
    """out/timing/<loop>.json (LoopTiming on the wall clock, `robot`: the same on the stamping clock, the
    robot-to-wall time ratio, and `extra`) and <loop>_periods.npy / <loop>_robot_periods.npy (every period)."""
    folder = Path(cfg.out) / "timing"
    folder.mkdir(parents=True, exist_ok=True)
    loop = mon.wall.loop
    np.save(folder / f"{loop}_periods.npy", np.asarray(mon.wall.periods))
    np.save(folder / f"{loop}_robot_periods.npy", np.asarray(mon.robot.periods))
    wall_s, robot_s = float(np.sum(mon.wall.periods)), float(np.sum(mon.robot.periods))
    info = {**asdict(mon.wall.summary()), "clock": cfg.clock, "robot": asdict(mon.robot.summary()),
            "robot_time_per_wall_s": robot_s / wall_s if wall_s > 0 else None, **(extra or {})}
    (folder / f"{loop}.json").write_text(json.dumps(info, indent=1))
