"""Where an episode's object lies and what the arm aims at: one pure function shared by the env and the runtime."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bgr.geometry import quat_apply, quat_mul
from bgr.objects.mesh import stable_rest_pose, top_height


def yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """wxyz quaternions of rotations by `yaw` about world z."""
    return np.stack([np.cos(yaw / 2), np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2)], axis=-1)


@dataclass(frozen=True)
class Placement:
    """Per episode (rows): object pose (7) at rest, rest height z_rest, object estimate (3), the palm's
    reach offset in the world frame (3) and the lift goal (3), world metres."""

    pose: np.ndarray
    z_rest: np.ndarray
    estimate: np.ndarray
    reach_offset: np.ndarray
    goal: np.ndarray


def place_objects(objs, object_xy: np.ndarray, object_yaw: np.ndarray, palm_offset: np.ndarray, table_z: float,
                  palm_quat: np.ndarray, cfg) -> Placement:
    """Objects (already scaled) on their stable face at `object_xy`, turned by `object_yaw`; the estimate is
    the top centre, the reach offset `cfg.reach_offset + palm_offset` in the palm frame, the goal the
    object's rest position raised by the arm's lift (GraspLiftConfig `cfg`)."""
    rests = [stable_rest_pose(o) for o in objs]
    quat = quat_mul(yaw_quat(object_yaw), np.stack([q for _, q in rests]))
    top = np.array([top_height(o, qi) for o, qi in zip(objs, quat)])
    z_rest = table_z + np.array([h for h, _ in rests])
    pose = np.concatenate([object_xy, z_rest[:, None], quat], axis=1)
    est = np.concatenate([object_xy, (z_rest + top)[:, None]], axis=1)
    offset = quat_apply(palm_quat, np.asarray(cfg.reach_offset) + palm_offset)   # world frame
    reach_z = est[:, 2] + offset[:, 2]
    goal = np.concatenate([object_xy, (z_rest + cfg.lift_z(table_z) - reach_z)[:, None]], 1)
    return Placement(pose, z_rest, est, offset, goal)
