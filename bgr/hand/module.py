"""The hand module: the blind grasp reflex of N hands, in numpy (or torch tensors), with no TorchRL and no simulator.

Per policy step it owns what lies between the hand's encoders and its servos: the joint history
the student sees (Eq. 3), the policy call, the split of the action into joint targets and the
grasp score, Eq. 1 with the engage override, and the score. The training env, the evaluation and
the real-robot runtime all drive the reflex through this one class:

    hand = HandModule.for_robot(robot, num_envs, student_obs=..., synergy=..., beta=...)
    hand.reset(ids, q_read, q_cmd)                  # episode start: history filled with the reading
    raw, score = hand.split(policy(hand.observation()))
    ... the arm module turns the score into engage ...
    q_tgt = hand.targets(raw, engage)               # -> low-level controller (Eq. 4) -> servos
    hand.record(q_read_next, q_cmd_next, q_tgt)     # after the physics (or the robot) has moved

With `tensor_device` the history and the joint vectors live in torch tensors there and every per-step
method takes and returns tensors (the same functions: bgr.arrays); resets may pass numpy rows.
"""

from __future__ import annotations

import numpy as np

from bgr.arrays import namespace, on_device
from bgr.control.synergy import SynergyBasis
from bgr.hand.history import JointHistory
from bgr.hand.targets import hand_targets, score_from_action, split_action

# What the blind student sees besides H frames of hand q (the paper's Table III block):
# "q_cmd": q - q_cmd (the velocity-field command, Eq. 4; the shipped student), "q_tgt": q - q_tgt
# (the policy's target after Eq. 1 and the engage override), "q": nothing else (H frames of q).
STUDENT_OBS = ("q_cmd", "q_tgt", "q")


class HandModule:
    """Joint history, action split, Eq. 1 targets and grasp score of N hands ((N, n) numpy arrays or tensors)."""

    def __init__(self, num_envs: int, lower, upper, pregrasp, *, synergy: SynergyBasis | None = None,
                 beta: float = 0.5, history: int = 5, student_obs: str = "q_cmd", tensor_device: str | None = None):
        if student_obs not in STUDENT_OBS:
            raise ValueError(f"HandModule(student_obs): expected one of {STUDENT_OBS}, got {student_obs!r}")
        self.lower, self.upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        self.pregrasp = np.asarray(pregrasp, dtype=float)
        self.dof = len(self.lower)
        self.num_envs = int(num_envs)
        self.synergy, self.beta, self.student_obs = synergy, float(beta), student_obs
        self.history = JointHistory(self.num_envs, history, self.dof, tensor_device)
        # lower, upper, pre-grasp where the per-step arrays live (the same numpy arrays without a device)
        self._joints = tuple(on_device(a, tensor_device) for a in (self.lower, self.upper, self.pregrasp))

    @classmethod
    def for_robot(cls, robot, num_envs: int, **kwargs) -> "HandModule":
        """The hand module of a RobotSpec's hand (its joint limits and pre-grasp posture)."""
        hand = robot.hand
        return cls(num_envs, hand.group.lower, hand.group.upper, hand.pregrasp, **kwargs)

    @property
    def obs_dim(self) -> int:
        """Width of the student observation: H frames of q, plus H frames of the error unless the mode is "q"."""
        frames = 1 if self.student_obs == "q" else 2
        return frames * self.history.q.shape[1] * self.dof

    def reset(self, ids: np.ndarray, q_read: np.ndarray, q_cmd: np.ndarray) -> None:
        """Start episodes in worlds `ids`: every frame is the reading; the error is against the command,
        or (mode "q_tgt", before any target exists) against the pre-grasp posture."""
        xp = namespace(q_read)
        pre = self.pregrasp if xp is np else xp.asarray(self.pregrasp, device=q_read.device)
        ref = xp.broadcast_to(pre, q_read.shape) if self.student_obs == "q_tgt" else q_cmd
        self.history.reset(ids, q_read, q_read - ref)

    def record(self, q_read: np.ndarray, q_cmd: np.ndarray, q_tgt: np.ndarray) -> None:
        """Push the frame of this policy step (every world): the reading and its error per `student_obs`."""
        self.history.push(q_read, q_read - (q_tgt if self.student_obs == "q_tgt" else q_cmd))

    def observation(self) -> np.ndarray:
        """(N, obs_dim): H frames of q, then (modes q_cmd, q_tgt) H frames of the error, oldest first."""
        if self.student_obs == "q":
            return namespace(self.history.q).reshape(self.history.q, (self.num_envs, -1))
        return self.history.observation()

    def split(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A policy action (N, n + 1) in [-1, 1] -> raw joint targets (N, n) and grasp score (N,) in [0, 1]."""
        raw, raw_score = split_action(action, self.dof)
        return raw, score_from_action(raw_score)

    def targets(self, raw: np.ndarray, engage: np.ndarray) -> np.ndarray:
        """q_tgt (N, n): Eq. 1 on the joint ranges where engaged, the pre-grasp posture elsewhere."""
        return hand_targets(raw, engage, *self._joints, self.synergy, self.beta)
