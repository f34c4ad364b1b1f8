"""What the grasp-and-lift terms read after a step or a reset: one snapshot of every world, each quantity read once.

Its arrays are all numpy, or all torch tensors on the backend's device (the env's tensor path).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Frame:
    """Per world (rows): the backend's reading, the palm pose, the hand joints as the policy reads them, and the
    quantities fixed at the episode's reset (world metres, wxyz quaternions)."""

    flags: np.ndarray            # (N, L) bool hand-link / object contact flags
    object_pose: np.ndarray      # (N, 7)
    object_vel: np.ndarray       # (N, 6) linear then angular
    palm_pose: np.ndarray        # (N, 7)
    hand_q: np.ndarray           # (N, n) hand joint readings the policy sees (encoder error included)
    faults: np.ndarray           # (N,) bool: physics fault or a non-finite policy action
    goal: np.ndarray             # (N, 3) object position to hold (p_goal)
    z_rest: np.ndarray           # (N,) settled object height
    table_z: float               # table top height
    contact_weights: np.ndarray  # (L,) coverage weight of each contact link
