"""The two-signal arm-hand interface (paper Sec. "Arm Module"): arm modules and what they exchange.

The arm sends a palm pose target and the engage signal g_t; it reads the palm pose, an estimate of
the object position, the hand's grasp score gamma_t and the episode time. Neither side sees the
other's internals, so any arm module (FSM, timer, planner, teleop) can drive a frozen hand policy.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


def _array(x, shape_tail: tuple[int, ...], name: str, dtype=float) -> np.ndarray:
    a = np.asarray(x, dtype=dtype)
    if a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail:
        tail = "".join(f", {s}" for s in shape_tail)
        raise ValueError(f"{name}: expected shape (N{tail}), got {a.shape}")
    return a


def _bool_array(x, name: str) -> np.ndarray:
    a = np.asarray(x)
    if a.ndim != 1:
        raise ValueError(f"{name}: expected shape (N,), got {a.shape}")
    if a.dtype != bool:
        if not np.all((a == 0) | (a == 1)):
            raise ValueError(f"{name}: expected booleans (or 0/1)")
        a = a.astype(bool)
    return a


@dataclass
class ArmCommand:
    """Arm -> low-level controller and hand: palm_target (N, 7) world pose (pos, wxyz), engage (N,) g_t."""

    palm_target: np.ndarray
    engage: np.ndarray

    def __post_init__(self) -> None:
        self.palm_target = _array(self.palm_target, (7,), "ArmCommand.palm_target")
        self.engage = _bool_array(self.engage, "ArmCommand.engage")
        if self.engage.shape[0] != self.palm_target.shape[0]:
            raise ValueError(f"ArmCommand: palm_target has {self.palm_target.shape[0]} worlds, "
                             f"engage {self.engage.shape[0]}")

    @property
    def num_envs(self) -> int:
        return self.palm_target.shape[0]


@dataclass
class ArmInput:
    """What an arm module reads each policy step, batched over N worlds.

    palm_pose (N, 7) world pose; object_estimate (N, 3) estimated object position (perception, not
    ground truth at deployment); score (N,) grasp score gamma_t in [0, 1]; time (N,) s since the
    episode started.
    """

    palm_pose: np.ndarray
    object_estimate: np.ndarray
    score: np.ndarray
    time: np.ndarray

    def __post_init__(self) -> None:
        self.palm_pose = _array(self.palm_pose, (7,), "ArmInput.palm_pose")
        self.object_estimate = _array(self.object_estimate, (3,), "ArmInput.object_estimate")
        self.score = _array(self.score, (), "ArmInput.score")
        self.time = _array(self.time, (), "ArmInput.time")
        N = self.palm_pose.shape[0]
        for name in ("object_estimate", "score", "time"):
            if getattr(self, name).shape[0] != N:
                raise ValueError(f"ArmInput.{name}: {getattr(self, name).shape[0]} worlds, palm_pose has {N}")

    @property
    def num_envs(self) -> int:
        return self.palm_pose.shape[0]


class ArmModule(ABC):
    """An arm controller behind the two-signal interface, batched over num_envs worlds."""

    def __init__(self, num_envs: int):
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"{type(self).__name__}(num_envs): expected a positive integer, got {num_envs}")
        self.num_envs = int(num_envs)

    def _check(self, arm_input: ArmInput) -> None:
        if arm_input.num_envs != self.num_envs:
            raise ValueError(f"{type(self).__name__}: ArmInput has {arm_input.num_envs} worlds, "
                             f"module was built for {self.num_envs}")

    def _env_ids(self, env_ids) -> np.ndarray:
        """Indices (int array) of the worlds to reset; None means all."""
        if env_ids is None:
            return np.arange(self.num_envs)
        ids = np.asarray(env_ids)
        if ids.dtype == bool:
            if ids.shape != (self.num_envs,):
                raise ValueError(f"{type(self).__name__}.reset(env_ids): boolean mask needs shape "
                                 f"({self.num_envs},), got {ids.shape}")
            return np.flatnonzero(ids)
        ids = ids.reshape(-1).astype(int)
        if ids.size and (ids.min() < 0 or ids.max() >= self.num_envs):
            raise ValueError(f"{type(self).__name__}.reset(env_ids): indices must be in [0, {self.num_envs})")
        return ids

    @abstractmethod
    def reset(self, env_ids, arm_input: ArmInput) -> None:
        """Start new episodes in worlds env_ids (indices, boolean mask or None = all).

        arm_input is the full batch (N worlds) at the reset state; only rows env_ids are read.
        """

    @abstractmethod
    def act(self, arm_input: ArmInput) -> ArmCommand:
        """One policy step: palm target and engage signal for all N worlds."""
