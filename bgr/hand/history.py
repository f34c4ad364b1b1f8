"""The blind student's observation: the last H frames of hand q and q - q_cmd (Eq. 3)."""

from __future__ import annotations

import numpy as np

from bgr.arrays import assign, namespace, on_device


class JointHistory:
    """Ring of the last H frames per world, read out oldest first as [q_{t-H..t-1}, dq_{t-H..t-1}].

    tensor_device None: numpy arrays; else torch tensors on that device (pushed frames must be tensors there).
    """

    def __init__(self, num_envs: int, length: int, dof: int, tensor_device: str | None = None):
        if length < 1:
            raise ValueError(f"history length: expected >= 1, got {length}")
        self.q = on_device(np.zeros((num_envs, length, dof)), tensor_device)
        self.dq = on_device(np.zeros((num_envs, length, dof)), tensor_device)

    def reset(self, env_ids: np.ndarray, q: np.ndarray, dq: np.ndarray) -> None:
        """Fill every frame of worlds `env_ids` with the given frame (n, dof)."""
        assign(self.q, env_ids, q[:, None, :])
        assign(self.dq, env_ids, dq[:, None, :])

    def push(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Append a frame for every world, dropping the oldest."""
        xp = namespace(self.q)
        self.q = xp.concat([self.q[:, 1:], q[:, None, :]], axis=1)
        self.dq = xp.concat([self.dq[:, 1:], dq[:, None, :]], axis=1)

    def observation(self) -> np.ndarray:
        """(num_envs, 2 H dof): all q frames, then all q - q_cmd frames, oldest first."""
        xp, n = namespace(self.q), self.q.shape[0]
        return xp.concat([xp.reshape(self.q, (n, -1)), xp.reshape(self.dq, (n, -1))], axis=1)
