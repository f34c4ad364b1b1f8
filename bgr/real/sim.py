"""A simulated robot behind the driver interface: one world of any sim backend, paced to wall-clock time.

With `realtime=True` a background thread runs the physics like a real robot runs its servo loop:
every control period it tracks the latest command for `period_s / dt` physics steps, publishes
the joint state, then sleeps to the next period boundary (`Pacer`); a boundary already past counts
as an overrun and the schedule restarts from now instead of bursting to catch up. With
`realtime=False` nothing runs by itself and the caller advances the world with `step()`
(lock-step, reproducible). The backend is built through `bgr.backends.make_backend`, so this
module imports no simulator.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from bgr.real.driver import Driver, Fault, FaultCode, JointCommand, JointState, NotEnabledError
from bgr.scene import SceneSpec
from bgr.backends import make_backend
from bgr.objects.mesh import rest_height


class Pacer:
    """Sleeps to successive multiples of `period` on an injected clock; counts and measures overruns."""

    def __init__(self, period: float, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep):
        if period <= 0:
            raise ValueError(f"Pacer period: expected > 0, got {period}")
        self.period, self._clock, self._sleep = period, clock, sleep
        self.deadline: float | None = None
        self.periods = 0
        self.overruns = 0
        self.worst_lateness = 0.0

    def wait(self) -> float:
        """End one period: sleep until its deadline, or (past it) count an overrun; returns the lateness, s."""
        now = self._clock()
        if self.deadline is None:
            self.deadline = now + self.period
        self.periods += 1
        late = now - self.deadline
        if late > 0.0:
            self.overruns += 1
            self.worst_lateness = max(self.worst_lateness, late)
            self.deadline = now + self.period
            return late
        self._sleep(self.deadline - now)
        self.deadline += self.period
        return 0.0


@dataclass(frozen=True)
class SimConfig:
    """Backend name, control period (a multiple of the physics step) and pacing."""

    backend: str = "mujoco"
    period_s: float = 0.004
    realtime: bool = True
    object_xy: tuple[float, float] = (0.5, 0.0)   # where the object rests at reset (on the table)
    clock: str = "wall"   # what states are stamped with: "wall" (the injected clock) or "sim" (simulation time)

    def __post_init__(self) -> None:
        if self.clock not in ("wall", "sim"):
            raise ValueError(f"SimConfig.clock: expected 'wall' or 'sim', got {self.clock!r}")


class SimDriver(Driver):
    """All joints of `scene.robot` (arm then hand) in one simulated world."""

    def __init__(self, scene: SceneSpec, config: SimConfig = SimConfig(), *,
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep):

        if scene.robot is None:
            raise ValueError("SimDriver: the scene has no robot")
        self.config, self.scene = config, scene
        self.joint_names = scene.robot.joint_names
        self.backend = make_backend(config.backend, scene, 1, num_threads=1)
        n = config.period_s / self.backend.dt
        if abs(n - round(n)) > 1e-6 or round(n) < 1:
            raise ValueError(f"SimConfig.period_s {config.period_s} is not a multiple of the physics step {self.backend.dt}")
        self.substeps = int(round(n))
        self._clock = clock
        self.pacer = Pacer(config.period_s, clock, sleep)
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._running = threading.Event()
        self._enabled = False
        self._closed = False
        self.sim_time = 0.0
        self.reset()

    def reset(self, q: np.ndarray | None = None, object_pose: np.ndarray | None = None) -> None:
        """Robot at `q` (default: home with the hand in pre-grasp), at rest, holding it; object at rest on the table."""

        robot = self.scene.robot
        q = robot.home if q is None else np.asarray(q, dtype=np.float64)
        if object_pose is None:
            x, y = self.config.object_xy
            object_pose = np.array([x, y, self.scene.table.top_center[2] + rest_height(self.scene.objects[0]),
                                    1.0, 0.0, 0.0, 0.0])
        with self._lock:
            self.backend.reset(np.array([0]), q[None], np.asarray(object_pose, dtype=np.float64)[None])
            self._cmd = (q.copy(), np.zeros_like(q))
            self._publish()

    def set_object(self, index: int, scale: float, mass: float, friction: float) -> None:
        """Swap the world's object for scene object `index` at `scale`, with its mass [kg] and friction (next `reset`)."""
        one = np.array([0])
        with self._lock:
            self.backend.set_object(one, np.array([index]), np.array([scale]))
            self.backend.set_object_mass(one, np.array([mass]))
            self.backend.set_object_friction(one, np.array([friction]))

    def object_pose(self) -> np.ndarray:
        """The object's pose (7: position, wxyz) now: ground truth, for judging episodes (no robot has it)."""
        with self._lock:
            return self.backend.object_state()[0][0].copy()

    def _publish(self) -> None:
        q, qd = self.backend.joint_state()
        self._state = JointState(position=q[0].copy(), velocity=qd[0].copy(), stamp=self.now())

    def step(self) -> None:
        """One control period of physics tracking the latest command (lock-step use; the thread calls it too)."""
        with self._lock:
            q_cmd, qd_cmd = self._cmd
            self.backend.step(np.broadcast_to(q_cmd, (1, self.substeps, self.dof)),
                              np.broadcast_to(qd_cmd, (1, self.substeps, self.dof)))
            self.sim_time += self.config.period_s
            self._publish()

    def _run(self) -> None:
        while self._running.is_set():
            self.step()
            self.pacer.wait()

    # ---------------------------------------------------------------- interface
    def now(self) -> float:
        """Simulation time with `clock="sim"` (the robot's clock runs as fast as the physics), else the injected clock."""
        return self.sim_time if self.config.clock == "sim" else self._clock()

    def enable(self) -> None:
        self._enabled = True
        if self.config.realtime and self._thread is None:
            self._running.set()
            self._thread = threading.Thread(target=self._run, name="sim-driver", daemon=True)
            self._thread.start()

    def read(self) -> JointState:
        with self._lock:
            return self._state

    def write(self, command: JointCommand) -> None:
        if not self._enabled:
            raise NotEnabledError("sim: write before enable()")
        q, qd = self._check_command(command)
        with self._lock:
            self._cmd = (q, qd)

    def stop(self) -> None:
        """Hold the measured position at zero velocity (the world keeps running, as a braked robot would)."""
        with self._lock:
            self._cmd = (self._state.position.copy(), np.zeros(self.dof))
        self._enabled = False

    def faults(self) -> tuple[Fault, ...]:
        with self._lock:
            bad = bool(self.backend.faults()[0])
        return (Fault(FaultCode.PHYSICS_FAULT, detail=f"{self.config.backend} world diverged"),) if bad else ()

    def close(self) -> None:
        self._running.clear()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self._enabled = False
        if not self._closed:
            self._closed = True
            self.backend.close()
