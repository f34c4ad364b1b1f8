"""Termination terms of the grasp-and-lift task: an episode ends when its world faults or its object falls off the table.

Truncation (the episode's time is up) is not a termination: the value bootstraps through it.
numpy arrays or torch tensors in, the same kind out (bgr.arrays).
"""

from __future__ import annotations

from functools import reduce
from typing import TYPE_CHECKING, Mapping

import numpy as np

from bgr.arrays import namespace
from bgr.tasks.grasp_lift.frame import Frame

if TYPE_CHECKING:
    from bgr.tasks.grasp_lift.config import GraspLiftConfig


def fell(object_z: np.ndarray, table_z: float, fall_height: float) -> np.ndarray:
    """True where the object's origin lies more than -fall_height below the table top (fall_height < 0)."""
    return object_z < table_z + fall_height


def fault_term(f: Frame, cfg: GraspLiftConfig) -> np.ndarray:
    xp = namespace(f.faults)
    return xp.astype(xp.asarray(f.faults), xp.bool)


def fell_term(f: Frame, cfg: GraspLiftConfig) -> np.ndarray:
    return fell(f.object_pose[:, 2], f.table_z, cfg.fall_height)


TERMS = {"physics_fault": fault_term, "fell": fell_term}


def any_of(flags: Mapping[str, np.ndarray]) -> np.ndarray:
    """Per world: whether any termination term holds."""
    return reduce(namespace(*flags.values()).logical_or, flags.values())


def truncated(steps: np.ndarray, max_steps: int, terminated: np.ndarray) -> np.ndarray:
    """Worlds whose episode reached `max_steps` policy steps without terminating."""
    return (steps >= max_steps) & ~terminated
