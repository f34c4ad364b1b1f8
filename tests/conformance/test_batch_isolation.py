"""Worlds are independent on every engine: a partial reset or a faulting world leaves the others untouched.

Expectation: determinism. Three worlds start in the same state and get the same commands, so worlds
0 and 2 must stay identical to each other and to a replay of world 0's own trajectory, whatever
world 1 does; a world reset to the start state replays that trajectory too. Runs on two worker
threads / processes so that worlds live in different shards where the engine shards them.
"""

from __future__ import annotations

import numpy as np

from bgr.objects.spec import ObjectSpec
from bgr.scene import SceneSpec

BOX = ObjectSpec("iso_box", "box", (0.025, 0.025, 0.025), mass=0.1)
START_OBJECT = np.array([0.55, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0])      # falls 7.5 cm onto the table
NSTEP = 25
EXPLODE_SPEED = 1e12       # m/s: beyond any engine's valid range (MuJoCo's is 1e10)


def _state(b) -> np.ndarray:
    """Everything the contract reads per world, flattened: (num_envs, ...)."""
    q, qd = b.joint_state()
    pose, vel = b.object_state()
    return np.concatenate([q, qd, pose, vel], axis=1)


def _scene(robot):
    return SceneSpec(robot=robot, objects=(BOX,))


def _command(robot, n: int, k: np.ndarray) -> np.ndarray:
    """(n, T, nq) joint commands: a slow move of the first arm joint and a hand closure, same in every world."""
    home = robot.home.astype(float)
    target = home.copy()
    target[0] += 0.3
    hand = robot.hand_slice
    target[hand] = home[hand] + 0.3 * (np.asarray(robot.hand.group.upper) - home[hand]).clip(0, None)
    s = (k / (4 * NSTEP))[:, None]
    return np.repeat((home + s * (target - home))[None], n, axis=0)


def _run(b, robot, k0: int) -> None:
    k = np.arange(k0, k0 + NSTEP)
    cmd = _command(robot, b.num_envs, k)
    b.step(cmd, np.zeros_like(cmd))


def test_partial_reset_leaves_other_worlds_untouched(backend_name, make, robot, measure):
    """reset(world 1) changes no other world; the reset world replays the trajectory of a fresh start."""
    b = make(backend_name, _scene(robot), 3, num_threads=2)
    home = np.tile(robot.home.astype(float), (3, 1))
    obj = np.tile(START_OBJECT, (3, 1))
    b.reset(np.arange(3), home, obj)
    _run(b, robot, 0)
    first = _state(b)
    np.testing.assert_allclose(first[0], first[2], atol=1e-9, err_msg="identical worlds diverged")
    _run(b, robot, NSTEP)
    before = _state(b)
    assert np.abs(before[0] - first[0]).max() > 1e-4, "the worlds did not move"
    b.reset([1], home[:1], obj[:1])
    after = _state(b)
    np.testing.assert_array_equal(after[[0, 2]], before[[0, 2]], err_msg="reset of world 1 changed another world")
    np.testing.assert_allclose(after[1, :b.nq], home[0], atol=1e-5)
    np.testing.assert_allclose(after[1, b.nq:2 * b.nq], 0.0, atol=1e-6)
    # World 1 restarts from the initial state; with the initial commands it must replay world 0's start.
    cmd = _command(robot, 3, np.arange(NSTEP))
    cmd[[0, 2]] = _command(robot, 2, np.arange(2 * NSTEP, 3 * NSTEP))
    b.step(cmd, np.zeros_like(cmd))
    replay = _state(b)
    err = np.abs(replay[1] - first[0]).max()
    measure("partial reset: replay error of the reset world", f"{err:.1e}")
    np.testing.assert_allclose(replay[1], first[0], atol=1e-4, err_msg="the reset world did not replay a fresh start")
    np.testing.assert_allclose(replay[0], replay[2], atol=1e-9, err_msg="untouched worlds diverged")
    assert not b.faults().any()


def test_a_faulting_world_is_flagged_and_the_others_keep_running(backend_name, make, robot, measure):
    """An exploding object (1e12 m/s) faults its world only; that world freezes; the others run on exactly."""
    b = make(backend_name, _scene(robot), 3, num_threads=2)
    home = np.tile(robot.home.astype(float), (3, 1))
    obj = np.tile(START_OBJECT, (3, 1))
    b.reset(np.arange(3), home, obj)
    _run(b, robot, 0)
    reference = _state(b)                       # world 0 after NSTEP steps, nothing else happening
    b.reset(np.arange(3), home, obj)
    b.apply_object_velocity([1], np.array([[EXPLODE_SPEED, 0.0, 0.0, 0.0, 0.0, 0.0]]))
    _run(b, robot, 0)
    faults = b.faults()
    assert faults.tolist() == [False, True, False], f"faults() = {faults.tolist()} after world 1 exploded"
    s1 = _state(b)
    np.testing.assert_allclose(s1[[0, 2]], reference[[0, 2]], atol=1e-6, err_msg="healthy worlds were disturbed")
    _run(b, robot, NSTEP)
    s2 = _state(b)
    assert np.abs(s2[0] - s1[0]).max() > 1e-5, "healthy worlds stopped advancing"
    np.testing.assert_array_equal(s2[1], s1[1], err_msg="the faulted world kept advancing")
    assert b.faults().tolist() == [False, True, False], "fault flag changed without a reset"
    b.reset([1], home[:1], obj[:1])
    assert not b.faults().any(), "reset did not clear the fault"
    cmd = _command(robot, 3, np.arange(NSTEP))
    b.step(cmd, np.zeros_like(cmd))
    assert not b.faults().any(), "the reset world faulted again"
    measure("fault: flagged worlds after an object at 1e12 m/s in world 1", str(faults.astype(int).tolist()))


def test_huge_gains_fault_or_stay_bounded(backend_name, make, robot, measure):
    """kp = 1e9 on a finger joint: the torque is clipped to the effort, so the world stays finite or is flagged."""
    b = make(backend_name, _scene(robot), 2, num_threads=1)
    home = np.tile(robot.home.astype(float), (2, 1))
    b.reset(np.arange(2), home, np.tile(START_OBJECT, (2, 1)))
    kp = np.tile(robot.stacked("kp").astype(float), (2, 1))
    kd = np.tile(robot.stacked("kd").astype(float), (2, 1))
    j = robot.hand_slice.start + 1
    kp[1, j] = 1e9
    b.set_gains(np.arange(2), kp, kd)
    cmd = home.copy()
    cmd[:, j] += 0.3
    b.hold(cmd, NSTEP)
    faults = b.faults()
    s = _state(b)
    q = b.joint_state()[0]
    lower, upper = (np.asarray(x) for x in b.joint_limits())
    measure("kp=1e9 on a finger joint: faulted / max |qd| of that world",
            f"{bool(faults[1])} / {np.abs(b.joint_state()[1][1]).max():.3g} rad/s")
    assert not faults[0], "the world with normal gains faulted"
    if not faults[1]:
        assert np.all(np.isfinite(s[1])), "an unflagged world has a non-finite state"
        assert np.all(q[1] > lower - 0.1) and np.all(q[1] < upper + 0.1), "an unflagged world left its joint limits"
