"""Jerk-limited trajectories (bgr.control.trajectory): limits by finite differences, closed-form durations,
continuity under re-targeting, named errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bgr.control.trajectory import ArmMotionLimits, JointSmoother, TrajectoryError, plan_move
from bgr.robot.loader import load_robot

DT = 0.005          # the arm module's rate in the paper (200 Hz)
RTOL = 1e-6         # finite-difference limits hold to 1e-6 of the limit (plus 1e-9 absolute)
rng = np.random.default_rng(3)


def default_limits() -> ArmMotionLimits:
    return ArmMotionLimits.from_spec(load_robot("default"))


def assert_within_limits(q: np.ndarray, dt: float, lim: ArmMotionLimits) -> None:
    """Velocity, acceleration and jerk from first, second and third differences of positions (K, ..., n).

    A k-th difference over dt is a weighted mean of the k-th derivative, so it is bounded by its limit.
    """
    for k, bound in ((1, lim.max_velocity), (2, lim.max_acceleration), (3, lim.max_jerk)):
        d = np.diff(q, n=k, axis=0) / dt ** k
        excess = np.abs(d) - bound * (1 + RTOL) - 1e-9
        assert excess.max() <= 0, f"derivative {k} exceeds its limit by {excess.max():.3g}"


def closed_form_rest_to_rest(d: float, v: float, a: float, j: float) -> float:
    """Minimum time of a rest-to-rest move of length d that reaches both v and a (d >= v (v/a + a/j), v >= a^2/j)."""
    assert v >= a * a / j and d >= v * (v / a + a / j)
    return d / v + v / a + a / j


def test_move_duration_is_the_closed_form_and_the_target_is_reached_then():
    lim = ArmMotionLimits(("a", "b"), max_velocity=[1.0, 2.0], max_acceleration=[2.0, 4.0], max_jerk=[10.0, 40.0])
    d = 1.0013                             # joint a, the slowest; 1.7013 s is not a whole number of steps
    start, target = np.array([0.2, -0.1]), np.array([0.2 + d, 0.3])
    traj = plan_move(lim, start, target, DT)
    assert traj.duration == pytest.approx(closed_form_rest_to_rest(d, 1.0, 2.0, 10.0), abs=1e-9)
    assert traj.time[-1] >= traj.duration > traj.time[-2]
    np.testing.assert_allclose(traj.position[-1], target, atol=1e-9)
    np.testing.assert_allclose(traj.velocity[-1], 0.0, atol=1e-9)
    # Not there before: still moving one sample earlier; 50 ms earlier still j t^3 / 6 = 2e-4 rad away.
    assert np.abs(traj.velocity[-2]).max() > 0
    assert np.abs(traj.position[traj.time <= traj.duration - 0.05][-1] - target).max() > 1e-4
    np.testing.assert_allclose(traj.position[0], start)
    assert_within_limits(traj.position, DT, lim)
    # The online smoother gets there on the same step count and says Finished then, not before.
    sm = JointSmoother(lim, 2, DT)
    sm.reset(None, np.stack([start, start]))
    steps = 0
    while not sm.finished.all():
        q = sm.step(np.stack([target, target]))
        steps += 1
        assert steps < 1000
    assert steps == len(traj.time) - 1
    np.testing.assert_allclose(q, np.stack([target, target]), atol=1e-9)


def test_stop_move_takes_the_closed_form_time():
    lim = ArmMotionLimits(("a",), 2.0, 2.0, 10.0)
    traj = plan_move(lim, [0.0], None, DT, start_velocity=[1.5])        # v0 >= a^2/j: brake at full deceleration
    assert traj.duration == pytest.approx(1.5 / 2.0 + 2.0 / 10.0, abs=1e-9)
    np.testing.assert_allclose([traj.velocity[-1], traj.acceleration[-1]], 0.0, atol=1e-9)
    assert_within_limits(traj.position, DT, lim)


def test_sampled_velocity_acceleration_and_jerk_stay_within_the_yaml_limits():
    lim = default_limits()
    mid, half = (lim.lower + lim.upper) / 2, (lim.upper - lim.lower) / 2
    for _ in range(5):
        a, b = mid + half * rng.uniform(-0.8, 0.8, (2, lim.dof))
        traj = plan_move(lim, a, b, DT)
        assert_within_limits(traj.position, DT, lim)
    # Online, re-targeted at random steps in 3 worlds.
    sm = JointSmoother(lim, 3, DT)
    sm.reset(None, mid + half * rng.uniform(-0.5, 0.5, (3, lim.dof)))
    target, qs = sm.position, [sm.position]
    for k in range(1500):
        if k % 97 == 0:
            target = mid + half * rng.uniform(-0.8, 0.8, (3, lim.dof))
        qs.append(sm.step(target))
    qs = np.array(qs)
    assert np.abs(np.diff(qs, axis=0)).max() > 0.5 * DT * lim.max_velocity.min()   # it did move fast
    assert_within_limits(qs, DT, lim)


def test_retargeting_mid_motion_is_continuous_in_position_velocity_and_acceleration():
    lim = default_limits()
    q0 = load_robot("default").arm_home[None].copy()
    sm = JointSmoother(lim, 1, DT)
    sm.reset(None, q0)
    a_target, b_target = q0 + 0.8, q0 - 0.4
    # Toward A until the acceleration has saturated but the velocity has not: mid-motion, accelerating hard.
    t_accel = float((lim.max_acceleration / lim.max_jerk).max()) + 0.25 * float((lim.max_velocity / lim.max_acceleration).min())
    for _ in range(int(round(t_accel / DT))):
        sm.step(a_target)
    before = [sm.position, sm.velocity, sm.acceleration]
    assert np.abs(before[1]).min() > 0.1 and np.abs(before[2]).min() > 0.5    # really mid-motion
    sm.step(b_target)                        # reverse
    after = [sm.position, sm.velocity, sm.acceleration]
    for (x0, x1), bound in zip(zip(before, after), (lim.max_velocity, lim.max_acceleration, lim.max_jerk)):
        assert np.all(np.abs(x1 - x0) <= bound * DT * (1 + RTOL) + 1e-12)
    for _ in range(2000):
        q = sm.step(b_target)
        if sm.finished.all():
            break
    assert sm.finished.all()
    np.testing.assert_allclose(q, b_target, atol=1e-9)


@pytest.mark.parametrize("field, value, words", [
    ("max_velocity", 0.0, ("max_velocity[0]", "'j0'", "> 0")),
    ("max_acceleration", [1.0, -2.0, 1.0], ("max_acceleration[1]", "'j1'", "> 0")),
    ("max_jerk", [1.0, 1.0, np.nan], ("max_jerk[2]", "'j2'", "finite")),
    ("max_jerk", [1.0, 1.0], ("max_jerk", "3 values")),
])
def test_bad_limits_are_refused_naming_the_field(field, value, words):
    kwargs = dict(max_velocity=1.0, max_acceleration=1.0, max_jerk=1.0) | {field: value}
    with pytest.raises(ValueError) as info:
        ArmMotionLimits(("j0", "j1", "j2"), **kwargs)
    for w in words:
        assert w in str(info.value), str(info.value)


def test_robot_without_acceleration_limits_is_refused_naming_the_yaml_field():
    spec = load_robot("default")
    with pytest.raises(ValueError, match="arm.max_acceleration"):
        ArmMotionLimits.from_spec(dataclasses.replace(spec, arm_max_acceleration=None))


def test_ruckig_errors_name_the_world_joint_and_limit():
    lim = default_limits()
    q0 = np.tile(load_robot("default").arm_home, (2, 1))
    sm = JointSmoother(lim, 2, DT)
    sm.reset(None, q0)
    bad = q0.copy()
    bad[1, 3] = lim.upper[3] + 0.1
    with pytest.raises(TrajectoryError) as info:
        sm.step(bad)
    assert (info.value.world, info.value.joint, info.value.limit) == (1, "joint4", "position")
    fast = np.zeros_like(q0)
    fast[0, 5] = 2 * lim.max_velocity[5]
    with pytest.raises(TrajectoryError) as info:
        sm.step(q0, target_velocity=fast)
    assert (info.value.world, info.value.joint, info.value.limit) == (0, "joint6", "max_velocity")
    # An invalid current state gets past our checks to Ruckig, whose RuckigError is named, not swallowed.
    state = q0.copy()
    state[1, 2] = np.nan
    sm.reset(None, state)
    with pytest.raises(TrajectoryError) as info:
        sm.step(q0)
    assert (info.value.world, info.value.joint, info.value.limit) == (1, "joint3", "position")
    assert "ruckig" in str(info.value) and "world 1" in str(info.value)
