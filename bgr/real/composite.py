"""Several drivers as one (e.g. the Flexiv arm and the Dynamixel hand as the full robot, arm joints first)."""

from __future__ import annotations

import numpy as np

from bgr.real.driver import Driver, DriverError, Fault, JointCommand, JointState


class CompositeDriver(Driver):
    """Concatenates its parts' joints in order; a failing part does not keep the others from their command."""

    def __init__(self, parts: list[Driver]):
        self.parts = list(parts)
        self.joint_names = tuple(name for d in self.parts for name in d.joint_names)
        self._slices, start = [], 0
        for d in self.parts:
            self._slices.append(slice(start, start + d.dof))
            start += d.dof

    def _each(self, call) -> None:
        errors = []
        for d, sl in zip(self.parts, self._slices):
            try:
                call(d, sl)
            except DriverError as e:
                errors.append(e)
        if errors:
            raise errors[0]

    def enable(self) -> None:
        self._each(lambda d, sl: d.enable())

    def now(self) -> float:
        """The first part's clock (the arm's): all parts stamp on the machine's monotonic clock."""
        return self.parts[0].now()

    def read(self) -> JointState:
        states = [d.read() for d in self.parts]

        def stack(attr):
            if all(getattr(s, attr) is None for s in states):
                return None
            return np.concatenate([getattr(s, attr) if getattr(s, attr) is not None else np.full(d.dof, np.nan)
                                   for s, d in zip(states, self.parts)])

        return JointState(position=np.concatenate([s.position for s in states]),
                          velocity=np.concatenate([s.velocity for s in states]),
                          stamp=min(s.stamp for s in states), effort=stack("effort"), current=stack("current"))

    def write(self, command: JointCommand) -> None:
        q, qd = self._check_command(command)
        self._each(lambda d, sl: d.write(JointCommand(q[sl], qd[sl])))

    def stop(self) -> None:
        self._each(lambda d, sl: d.stop())

    def faults(self) -> tuple[Fault, ...]:
        return tuple(f for d in self.parts for f in d.faults())

    def close(self) -> None:
        self._each(lambda d, sl: d.close())
