"""`set_object_pose` on every engine: exact read-back, zero velocity, other worlds and the robot untouched, then physics.

Expectations are written here: the pose read back is the one written (quaternion normalised), the
velocity is zero, an object teleported into the air falls as z0 - g t^2 / 2, one teleported onto the
table at its half height stays there.
"""

from __future__ import annotations

import numpy as np

from bgr.objects.spec import ObjectSpec
from bgr.scene import SceneSpec, TableSpec
from scene_helpers import no_joints

G = 9.81
BOX = ObjectSpec("pose_box", "box", (0.03, 0.02, 0.025), mass=0.2)
SPHERE = ObjectSpec("pose_sphere", "sphere", (0.03,), mass=0.1)


def _pose(pos, quat=(1.0, 0.0, 0.0, 0.0)) -> np.ndarray:
    return np.concatenate([np.asarray(pos, float), np.asarray(quat, float)])


def test_set_object_pose_teleports_at_rest_then_physics_resumes(backend_name, make, measure):
    """Moving objects are teleported (pose exact, velocity 0); a world not named keeps its state; fall and rest follow."""
    table = TableSpec()
    top = table.top_center[2]
    b = make(backend_name, SceneSpec(robot=None, objects=(BOX, SPHERE, SPHERE), table=table), 3)
    start = np.stack([_pose((0.45, -0.2, top + 0.025)), _pose((0.55, 0.0, top + 0.2)), _pose((0.65, 0.2, top + 0.03))])
    b.reset(np.arange(3), no_joints(3), start)
    b.apply_object_velocity([0, 1, 2], np.array([[0.3, 0.0, 0.2, 0.0, 0.0, 1.0], [0.0, 0.2, 0.0, 2.0, 0.0, 0.0],
                                                 [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]]))
    b.hold(no_joints(3), 10)                     # all three in motion
    before_pose, before_vel = b.object_state()
    assert np.linalg.norm(before_vel, axis=1).min() > 0.05

    # World 0: onto the table at its half height, yawed 30 deg (quaternion given unnormalised, x2);
    # world 1: 30 cm above the table, tilted; world 2 is not named.
    yaw = np.radians(30.0)
    q_rest = 2.0 * np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    q_tilt = np.array([np.cos(0.2), np.sin(0.2), 0.0, 0.0])
    target = np.stack([_pose((0.5, -0.1, top + 0.025), q_rest), _pose((0.6, 0.1, top + 0.3), q_tilt)])
    b.set_object_pose(np.array([0, 1]), target)
    pose, vel = b.object_state()
    expect = target.copy()
    expect[:, 3:] /= np.linalg.norm(expect[:, 3:], axis=1, keepdims=True)
    err_p = np.abs(pose[:2, :3] - expect[:, :3]).max()
    dots = np.abs(np.einsum("ij,ij->i", pose[:2, 3:], expect[:, 3:]))
    measure("set_object_pose: read-back pos err / quat |dot| / |v|", f"{err_p:.1e} m / {dots.min():.8f} / "
            f"{np.abs(vel[:2]).max():.1e}")
    assert err_p < 1e-6, f"teleported positions {pose[:2, :3]} differ from {expect[:, :3]}"
    assert dots.min() > 1.0 - 1e-6, f"teleported orientations {pose[:2, 3:]}, expected {expect[:, 3:]}"
    assert np.abs(vel[:2]).max() < 1e-6, f"teleported objects move at {vel[:2]}"
    np.testing.assert_array_equal(pose[2], before_pose[2])     # the world not named is untouched
    np.testing.assert_array_equal(vel[2], before_vel[2])

    # Physics after the teleport: world 1 falls freely from rest, world 0 rests where it was put.
    nstep = 40
    b.hold(no_joints(3), nstep)
    t = nstep * b.dt
    pose2, vel2 = b.object_state()
    fall = expect[1, 2] - pose2[1, 2]
    # The closed form g t^2 / 2 and semi-implicit Euler's g dt^2 n (n + 1) / 2 (v updated first) differ
    # by g t dt / 2 = 3.1 mm here; an engine must fall within that band (0.5 mm slack).
    lo, hi = G * t * t / 2, G * b.dt**2 * nstep * (nstep + 1) / 2
    measure("set_object_pose: fall in 0.16 s, mm (g t^2/2 .. Euler) / rest drift (mm)",
            f"{fall * 1e3:.2f} ({lo * 1e3:.2f} .. {hi * 1e3:.2f}) / "
            f"{np.abs(pose2[0, :3] - expect[0, :3]).max() * 1e3:.3f}")
    assert lo - 5e-4 < fall < hi + 5e-4, f"fell {fall * 1e3:.2f} mm in {t} s, free fall gives {lo * 1e3:.2f} .. {hi * 1e3:.2f}"
    np.testing.assert_allclose(pose2[1, :2], expect[1, :2], atol=1e-6)     # straight down, from rest
    np.testing.assert_allclose(vel2[1, :3], [0.0, 0.0, -G * t], atol=0.05)
    assert np.abs(pose2[0, :3] - expect[0, :3]).max() < 5e-4, "the object put on the table moved"
    assert np.abs(vel2[0, :3]).max() < 5e-3
    assert not b.faults().any()


def test_set_object_pose_leaves_the_robot_alone(backend_name, make, robot):
    """Joint positions and velocities are bit-for-bit those before the call; the robot keeps holding afterwards."""
    b = make(backend_name, SceneSpec(robot=robot, objects=(SPHERE,)), 1)
    home = robot.home.astype(float)[None]
    table = TableSpec()
    b.reset([0], home, _pose((0.55, 0.0, table.top_center[2] + 0.03))[None])
    b.hold(home, 5)
    q, qd = b.joint_state()
    b.set_object_pose([0], _pose((0.7, 0.25, table.top_center[2] + 0.03))[None])
    q2, qd2 = b.joint_state()
    np.testing.assert_array_equal(q2, q)
    np.testing.assert_array_equal(qd2, qd)
    np.testing.assert_allclose(b.object_state()[0][0, :3], [0.7, 0.25, table.top_center[2] + 0.03], atol=1e-6)
    b.hold(home, 5)
    assert np.abs(b.joint_state()[0] - home).max() < 0.01
    assert not b.faults().any()


def test_set_object_pose_rejects_bad_input(backend_name, make):
    """Wrong shapes, non-finite values and zero quaternions raise ValueError."""
    b = make(backend_name, SceneSpec(robot=None, objects=(SPHERE,)), 2)
    good = np.stack([_pose((0.5, 0.0, 0.1)), _pose((0.6, 0.0, 0.1))])
    for bad in (good[:1], good[:, :6], np.where(np.arange(7) == 0, np.nan, good),
                np.concatenate([good[:, :3], np.zeros((2, 4))], axis=1)):
        try:
            b.set_object_pose(np.array([0, 1]), bad)
        except ValueError:
            continue
        raise AssertionError(f"set_object_pose accepted {bad.tolist()}")
