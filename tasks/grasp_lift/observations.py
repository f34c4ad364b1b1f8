"""Observation terms of the grasp-and-lift task, and the nominal ranges that normalise every observation.

The teacher sees contact flags, the object in the palm frame and the hand joints; the critic also
the object's world position and velocity. The blind student's observation (H frames of hand q and,
per student observation mode, of q - q_cmd, q - q_tgt or nothing) is the hand module's joint
history (bgr.hand.module), the same code a robot runs; here only its normalisation lives.
The terms take a Frame of numpy arrays or of torch tensors and return the same kind (bgr.arrays).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from bgr.arrays import namespace
from bgr.geometry import quat_apply, quat_conj
from bgr.tasks.grasp_lift.frame import Frame

if TYPE_CHECKING:
    from bgr.robot.spec import RobotSpec
    from bgr.tasks.grasp_lift.config import GraspLiftConfig

def object_in_palm(palm_pose: np.ndarray, object_pos: np.ndarray) -> np.ndarray:
    """Object positions (N, 3) in the palm frame of palm poses (N, 7)."""
    return quat_apply(quat_conj(palm_pose[:, 3:]), object_pos - palm_pose[:, :3])


def teacher(f: Frame, cfg: GraspLiftConfig) -> np.ndarray:
    """(N, L + 3 + n): contact flags, the object in the palm frame, hand q as read."""
    xp = namespace(f.flags)
    return xp.concat([xp.astype(f.flags, xp.float64), object_in_palm(f.palm_pose, f.object_pose[:, :3]), f.hand_q],
                     axis=1)


def critic(f: Frame, cfg: GraspLiftConfig) -> np.ndarray:
    """(N, L + 3 + n + 9): the teacher's observation, then the object's world position and velocity."""
    return namespace(f.object_pose).concat([teacher(f, cfg), f.object_pose[:, :3], f.object_vel], axis=1)


TERMS = {"observation": teacher, "critic_observation": critic}


def student_scale(mode: str, mid: np.ndarray, half: np.ndarray, history: int) -> tuple[np.ndarray, np.ndarray]:
    """(offset, scale) of the student observation in `mode`: H frames of q about the joint-range middle over
    half the range; then H error frames about 0, q - q_cmd over 0.2 rad (the command leads q by at most the
    servo lag), q - q_tgt over half the range (the
    target can be anywhere in it); mode "q" has no error frames."""
    q_part = (np.tile(mid, history), np.tile(half, history))
    if mode == "q":
        return q_part
    err = np.full(history * len(mid), 0.2) if mode == "q_cmd" else np.tile(half, history)
    return np.concatenate([q_part[0], np.zeros(history * len(mid))]), np.concatenate([q_part[1], err])


def scales(robot: RobotSpec, cfg: GraspLiftConfig, table_z: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(offset, scale) per observation key, mapping it to roughly [-1, 1]: nominal ranges, not statistics.

    Contact flags as they are; the object in the palm frame over 0.1 m; hand joints about the middle of
    their range over half the range; the object's world position about the spawn box centre (0.1 m
    above the table) over 0.2 m, its velocity over 0.5 m/s (rad/s); the student per `student_scale`.
    """
    hand, L = robot.hand.group, len(robot.hand.contact_links)
    mid, half = (hand.upper + hand.lower) / 2, np.maximum((hand.upper - hand.lower) / 2, 1e-3)
    spawn = [np.mean(cfg.spawn_x), np.mean(cfg.spawn_y), table_z + 0.1]
    obs = (np.concatenate([np.zeros(L + 3), mid]), np.concatenate([np.ones(L), np.full(3, 0.1), half]))
    return {
        "observation": obs,
        "critic_observation": (np.concatenate([obs[0], spawn, np.zeros(6)]),
                               np.concatenate([obs[1], np.full(3, 0.2), np.full(6, 0.5)])),
        "student_observation": student_scale(cfg.student_obs, mid, half, cfg.history),
    }
