"""The blind student's observation: the last H frames of hand q and q - q_cmd (Eq. 3)."""

from __future__ import annotations

import numpy as np


class JointHistory:
    """Ring of the last H frames per world, read out oldest first as [q_{t-H..t-1}, dq_{t-H..t-1}]."""

    def __init__(self, num_envs: int, length: int, dof: int):
        if length < 1:
            raise ValueError(f"history length: expected >= 1, got {length}")
        self.q = np.zeros((num_envs, length, dof))
        self.dq = np.zeros((num_envs, length, dof))

    def reset(self, env_ids: np.ndarray, q: np.ndarray, dq: np.ndarray) -> None:
        """Fill every frame of worlds `env_ids` with the given frame (n, dof)."""
        self.q[env_ids] = q[:, None, :]
        self.dq[env_ids] = dq[:, None, :]

    def push(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Append a frame for every world, dropping the oldest."""
        self.q = np.concatenate([self.q[:, 1:], q[:, None, :]], axis=1)
        self.dq = np.concatenate([self.dq[:, 1:], dq[:, None, :]], axis=1)

    def observation(self) -> np.ndarray:
        """(num_envs, 2 H dof): all q frames, then all q - q_cmd frames, oldest first."""
        n = self.q.shape[0]
        return np.concatenate([self.q.reshape(n, -1), self.dq.reshape(n, -1)], axis=1)
