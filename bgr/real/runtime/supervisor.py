"""Starts the three loops as OS processes, watches them, and always cleans them up.

The hand and arm processes start first and report ready (TorchRL-free imports and the student
take seconds); then the low-level process moves the robot. If the hand or arm process exits while
the low-level one runs, the supervisor tells it to latch a stop naming the process (faster than
the watchdog's timeout). Fault injection `kill_hand` / `kill_arm` is done here (SIGKILL).
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import multiprocessing.connection
import os
import signal
import time
from dataclasses import dataclass, field

from bgr.real.runtime.config import RuntimeConfig
from bgr.real.runtime.messages import DONE, SHUTDOWN, STOP, TRIGGER, ControlMsg, codecs
from bgr.real.runtime.transport import open_channel

LOOPS = ("hand", "arm", "lowlevel")
STOP_CODES = {"hand": 1, "arm": 2}


class RuntimeFailure(RuntimeError):
    """A process did not start or the run did not end in time."""


@dataclass
class SupervisorReport:
    """What the supervisor saw: exit codes, kills, exits it detected; stamps on the run's clock (cfg.clock:
    the newest joint-state stamp with "robot", CLOCK_MONOTONIC with "wall")."""

    exitcodes: dict = field(default_factory=dict)
    killed: dict = field(default_factory=dict)
    exits_detected: dict = field(default_factory=dict)


def _entry(loop: str, cfg: RuntimeConfig, ready) -> None:
    importlib.import_module(f"bgr.real.runtime.{loop}_loop").main(cfg, ready)


def run(cfg: RuntimeConfig, n_arm: int, n_hand: int, start_timeout_s: float = 120.0) -> SupervisorReport:
    c = codecs(n_arm, n_hand)
    topics = {t: open_channel(cfg.transport, cfg.channel(t), c[t], create=True, writer=t == "control") for t in c}
    ctx = mp.get_context("spawn")
    report, procs = SupervisorReport(), {}
    control_seq = 0

    def now() -> float:
        if cfg.clock == "wall":
            return time.monotonic()
        st = topics["state"].read()
        return st.stamp if st is not None else 0.0

    def control(command: int, code: int = 0) -> None:
        nonlocal control_seq
        control_seq += 1
        topics["control"].write(ControlMsg(control_seq, now(), command, code))

    try:
        for loop in LOOPS:
            ready = ctx.Event()
            procs[loop] = ctx.Process(target=_entry, args=(loop, cfg, ready), name=f"bgr-{loop}")
            procs[loop].start()
            if not ready.wait(start_timeout_s):
                raise RuntimeFailure(f"the {loop} process did not start within {start_timeout_s} s")
        kill = {"kill_hand": "hand", "kill_arm": "arm"}.get(cfg.fault.kind)
        state = topics["state"]
        deadline = time.monotonic() + cfg.max_run_s + 60.0
        low = procs["lowlevel"]
        while low.is_alive():
            if time.monotonic() > deadline:
                raise RuntimeFailure(f"the run did not end within {cfg.max_run_s} s")
            mp.connection.wait([p.sentinel for p in procs.values()], timeout=0.005)
            st = state.read()
            if kill and kill not in report.killed and st is not None and st.flags & TRIGGER:
                os.kill(procs[kill].pid, signal.SIGKILL)
                report.killed[kill] = now()
            finishing = st is not None and st.flags & DONE      # the loops end by themselves now
            for name in ("hand", "arm"):
                if name not in report.exits_detected and not procs[name].is_alive() and not finishing:
                    report.exits_detected[name] = now()
                    control(STOP, STOP_CODES[name])
        if low.exitcode != 0:
            raise RuntimeFailure(f"the low-level process failed (exit code {low.exitcode}); see its log")
    finally:
        control(SHUTDOWN)
        for p in procs.values():
            p.join(timeout=10.0)
        for p in procs.values():
            if p.is_alive():
                p.terminate()
                p.join(timeout=3.0)
            if p.is_alive():
                p.kill()
                p.join(timeout=3.0)
        report.exitcodes = {k: p.exitcode for k, p in procs.items()}
        for t in topics.values():
            t.close()
    return report
