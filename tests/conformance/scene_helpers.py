"""Small helpers shared by the robot-free conformance cases: object poses, empty joint commands, drop tests."""

from __future__ import annotations

import math

import numpy as np


def object_poses(positions, quats=None) -> np.ndarray:
    """(n, 7) object poses (position, wxyz quaternion; identity when `quats` is None)."""
    p = np.atleast_2d(np.asarray(positions, dtype=float))
    out = np.zeros((len(p), 7))
    out[:, :3] = p
    out[:, 3:] = [1.0, 0.0, 0.0, 0.0] if quats is None else quats
    return out


def no_joints(n: int) -> np.ndarray:
    """The joint command of n robot-free worlds."""
    return np.zeros((n, 0))


def drop_and_rest(b, objects, xy, rest_height: dict, top: float, lift: float, steps: int = 375):
    """Drop objects[i] from `lift` above its rest height at xy[i], hold `steps` physics steps.

    Returns ({name: rest height error, m}, object poses, object velocities).
    """
    n = len(objects)
    start = [(x, y, top + rest_height[o.name] + lift) for (x, y), o in zip(xy, objects)]
    b.reset(np.arange(n), no_joints(n), object_poses(start))
    b.hold(no_joints(n), steps)
    pose, vel = b.object_state()
    err = {o.name: pose[i, 2] - (top + rest_height[o.name]) for i, o in enumerate(objects)}
    return err, pose, vel


def tilt_deg(quat) -> float:
    """Angle between a body's z axis (wxyz quaternion) and the vertical, degrees."""
    w, x, y, z = np.asarray(quat, float) / np.linalg.norm(quat)
    return math.degrees(math.acos(min(1.0, 1 - 2 * (x * x + y * y))))
