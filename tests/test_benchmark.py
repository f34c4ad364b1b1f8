"""The moving-robot trajectory of `bgr bench` against its closed form."""

import numpy as np

from bgr.benchmark import ARM_AMPLITUDE, ARM_HZ, moving_trajectory
from bgr.robot.loader import load_robot


def test_moving_trajectory_is_periodic_within_v_max_and_its_velocity_is_its_derivative():
    robot = load_robot("default")
    dt = 0.004
    q, qd = moving_trajectory(robot, dt)
    hand = robot.hand
    # The hand blends from the pre-grasp posture to the closed one and back; the arm swings about home.
    np.testing.assert_allclose(q[0, robot.hand_slice], hand.pregrasp)
    np.testing.assert_allclose(q[len(q) // 2, robot.hand_slice], hand.close, atol=1e-9)
    np.testing.assert_allclose(np.abs(q[:, robot.arm_slice] - robot.arm_home).max(), ARM_AMPLITUDE, rtol=1e-3)
    assert (len(q) * dt * ARM_HZ) % 1 < 1e-9 or (len(q) * dt * ARM_HZ) % 1 > 1 - 1e-9   # whole arm swings
    assert np.abs(qd[:, robot.hand_slice]).max() <= hand.v_max + 1e-12
    # qd is dq/dt: central differences (wrapping, the trajectory is periodic) agree to O(dt^2).
    fd = (np.roll(q, -1, axis=0) - np.roll(q, 1, axis=0)) / (2 * dt)
    np.testing.assert_allclose(fd, qd, atol=1e-3)
