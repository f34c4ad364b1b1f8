"""The paper's scripted-closure baseline hand: command the closed posture and let Eq. 4 set the rate.

The velocity field closes the fingers at v_max until contact stops them; the command keeps going,
so the PD servo pushes until it saturates at its effort limit ("close until the actuators
saturate"). It never signals a grasp (score 0): pair it with a timer arm that lifts.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase


def joint_range_to_action(q, lower, upper) -> np.ndarray:
    """Inverse of `action_to_joint_range`: joint values -> raw actions in [-1, 1]."""
    q, lower, upper = (np.asarray(x, dtype=float) for x in (q, lower, upper))
    span = np.where(upper > lower, upper - lower, 1.0)
    return np.clip(2.0 * (q - lower) / span - 1.0, -1.0, 1.0)


class ScriptedClosure:
    """A TorchRL-style policy (td -> td with "action"): closed hand posture, grasp score 0."""

    def __init__(self, close_posture, lower, upper, num_envs: int):
        raw = joint_range_to_action(close_posture, lower, upper)
        self.action = torch.as_tensor(np.concatenate([raw, [-1.0]]), dtype=torch.float32).expand(num_envs, -1)

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        td["action"] = self.action.clone()
        return td
