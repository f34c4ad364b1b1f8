"""The safety rules and the stop profile as pure functions: each rule on and just past its boundary; the
stop's deceleration by finite differences against its bound and its closed-form stopping distance."""

from __future__ import annotations

import numpy as np
import pytest

from bgr.real.safety import rules
from bgr.real.safety.stop import stop_duration, stop_profile

EPS = 1e-9
LO, HI = np.array([-1.0, -2.0]), np.array([1.0, 0.5])


def test_position_limit_on_and_past_the_boundary():
    out, hits = rules.clip_position(np.array([1.0, -2.0]), LO, HI)
    assert hits == [] and out.tolist() == [1.0, -2.0]
    out, hits = rules.clip_position(np.array([1.0 + EPS, -2.0 - EPS]), LO, HI)
    assert out.tolist() == [1.0, -2.0]
    assert hits == [rules.Hit(0, 1.0 + EPS, 1.0), rules.Hit(1, -2.0 - EPS, -2.0)]


def test_velocity_limit_on_and_past_the_boundary():
    v = np.array([0.8, 0.8])
    assert rules.clip_velocity(np.array([0.8, -0.8]), v)[1] == []
    out, hits = rules.clip_velocity(np.array([0.8 + EPS, -0.8 - EPS]), v)
    assert out.tolist() == [0.8, -0.8] and [h.limit for h in hits] == [0.8, -0.8]


def test_rate_limit_on_and_past_the_boundary():
    last, v, dt = np.array([0.25, -0.5]), np.array([2.0, 2.0]), 0.001      # step 2 mm rad per period
    on = last + np.array([0.002, -0.002])
    out, hits = rules.rate_limit(on, last, v, dt)
    assert hits == [] and np.array_equal(out, on)
    out, hits = rules.rate_limit(last + np.array([0.002 + EPS, 0.0]), last, v, dt)
    assert out[0] == last[0] + 0.002 and len(hits) == 1
    assert hits[0].joint == 0 and hits[0].limit == 2.0 and hits[0].value == pytest.approx((0.002 + EPS) / dt)


def test_torque_limit_on_and_past_the_boundary():
    q_meas, effort, kp = np.array([0.1, 0.2]), np.array([2.0, 39.0]), np.array([3.0, 100.0])
    reach = effort / kp                                       # 0.667 and 0.39 rad of tracking error
    on = q_meas + np.array([reach[0], -reach[1]])
    assert rules.torque_limit(on, q_meas, effort, kp)[1] == []
    out, hits = rules.torque_limit(q_meas + reach + EPS, q_meas, effort, kp)
    np.testing.assert_allclose(out, q_meas + reach, rtol=0, atol=1e-15)
    assert [h.limit for h in hits] == [2.0, 39.0]
    assert hits[0].value == pytest.approx(3.0 * (reach[0] + EPS))


def test_torque_limit_ignores_joints_without_a_measurement():
    out, hits = rules.torque_limit(np.array([5.0]), np.array([np.nan]), np.array([1.0]), np.array([1.0]))
    assert out.tolist() == [5.0] and hits == []


def test_non_finite_flags_nan_and_both_infinities():
    assert [h.joint for h in rules.non_finite(np.array([0.0, np.nan, np.inf, -np.inf, 1.0]))] == [1, 2, 3]


@pytest.mark.parametrize("seed", range(5))
def test_stop_profile_decelerates_within_its_bound_to_rest(seed):
    rng = np.random.default_rng(seed)
    q0, v0, a_max, dt = rng.normal(size=7), rng.uniform(-1.5, 1.5, size=7), 2.0, 0.001
    T = stop_duration(v0, a_max)
    assert T == pytest.approx(np.abs(v0).max() / a_max)
    t = np.arange(0.0, T + 0.05, dt)
    q = np.array([stop_profile(q0, v0, a_max, ti)[0] for ti in t])
    # the first sample continues the motion at v0 (q(-dt) = q0 - v0 dt), so the start is checked too
    q = np.vstack([q0 - v0 * dt, q])
    accel = np.diff(q, n=2, axis=0) / dt**2
    assert np.abs(accel).max() <= a_max * (1 + 1e-6)
    vel = np.diff(q, axis=0) / dt
    assert np.all(vel * v0 >= -1e-12)                         # never reverses
    np.testing.assert_allclose(q[-1], q0 + v0 * T / 2, atol=1e-12)   # closed-form stopping distance
    _, v_end = stop_profile(q0, v0, a_max, T)
    assert np.all(v_end == 0.0)


def test_stop_from_rest_stays_put():
    q, v = stop_profile(np.ones(3), np.zeros(3), 2.0, 0.5)
    assert q.tolist() == [1.0] * 3 and v.tolist() == [0.0] * 3


def test_stop_profile_with_a_bound_per_joint():
    q0, v0, a_max, dt = np.zeros(3), np.array([1.0, -1.0, 0.5]), np.array([4.0, 1.0, 0.5]), 0.001
    T = stop_duration(v0, a_max)
    assert T == pytest.approx(1.0)                             # joint 1 (and joint 2) need the longest
    q = np.array([stop_profile(q0, v0, a_max, t)[0] for t in np.arange(0.0, T + 0.01, dt)])
    accel = np.abs(np.diff(np.vstack([q0 - v0 * dt, q]), n=2, axis=0)) / dt**2
    assert np.all(accel.max(axis=0) <= a_max * (1 + 1e-6))


def test_beyond_limits_names_joints_past_a_limit_by_more_than_the_tolerance():
    lower, upper, tol = np.array([-1.0, -1.0, -1.0, -1.0]), np.array([1.0, 1.0, 1.0, 1.0]), 0.02
    q = np.array([1.0 + 0.025, 1.0 + 0.015, -1.0 - 0.5, 0.3])
    hits = rules.beyond_limits(q, lower, upper, tol)
    assert [(h.joint, h.value, h.limit) for h in hits] == [(0, 1.025, 1.0), (2, -1.5, -1.0)]
    assert rules.beyond_limits(q, lower, upper, 0.6) == []
