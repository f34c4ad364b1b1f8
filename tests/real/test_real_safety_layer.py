"""The safety layer on the default robot's YAML limits: each rule at its boundary, NaN never passing, the
watchdog's hold / stop / latch, the e-stop path, and the JSON lines naming each cause. Time is explicit."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from bgr.real.safety import GroupCommand, InterventionLog, SafetyConfig, SafetyLayer

DT = 0.001


@pytest.fixture(scope="module")
def spec():
    from bgr.robot.loader import load_robot

    return load_robot("default")


@pytest.fixture
def stream():
    return io.StringIO()


def layer_at(spec, q, stream, **config):
    layer = SafetyLayer(spec, SafetyConfig(period_s=DT, **config), InterventionLog(stream))
    layer.start(q, 0.0)
    return layer


def lines(stream):
    return [json.loads(line) for line in stream.getvalue().splitlines()]


def arm_of(spec, q):
    return q[spec.arm_slice]


def hand_of(spec, q):
    return q[spec.hand_slice]


def test_limits_come_from_the_robot_yaml(spec):
    from bgr.real.safety import group_limits

    arm, hand = group_limits(spec, SafetyConfig())
    np.testing.assert_array_equal(arm.lower, spec.arm.lower)
    np.testing.assert_array_equal(hand.upper, spec.hand.group.upper)
    np.testing.assert_array_equal(arm.effort, spec.arm.effort)
    np.testing.assert_array_equal(arm.velocity, spec.arm_max_velocity)          # arm.max_velocity
    np.testing.assert_array_equal(hand.velocity, np.full(20, 1.2 * spec.hand.v_max))
    np.testing.assert_array_equal(SafetyLayer(spec).arm_deceleration, spec.arm_max_acceleration)
    assert group_limits(spec, SafetyConfig(arm_velocity_rad_s=0.5))[0].velocity.tolist() == [0.5] * 7


def test_default_rate_limit_is_the_yaml_velocity_per_joint(spec, stream):
    q = spec.home.copy()
    layer = layer_at(spec, q, stream)
    step = spec.arm_max_velocity * DT                            # 2.09 .. 4.89 mrad per period
    out = layer.filter(DT, q, GroupCommand(arm_of(spec, q) + 2 * step, DT), GroupCommand(hand_of(spec, q), DT))
    np.testing.assert_allclose(out.position[spec.arm_slice] - arm_of(spec, q), step, rtol=0, atol=1e-15)
    (line,) = lines(stream)
    assert line["cause"] == "rate_limit" and line["limits"] == pytest.approx(spec.arm_max_velocity.tolist())


def test_position_limit_exactly_at_and_past_the_yaml_limit(spec, stream):
    upper = spec.arm.upper[0]
    q = spec.home.copy()
    q[0] = upper - 1e-4                                     # within one rate step of the limit
    layer = layer_at(spec, q, stream)
    arm = arm_of(spec, q).copy()
    arm[0] = upper
    out = layer.filter(DT, q, GroupCommand(arm, DT), GroupCommand(hand_of(spec, q), DT))
    assert out.position[0] == upper and lines(stream) == []
    arm[0] = upper + 1e-6
    out = layer.filter(2 * DT, q, GroupCommand(arm, 2 * DT), GroupCommand(hand_of(spec, q), 2 * DT))
    assert out.position[0] == upper
    (line,) = lines(stream)
    assert (line["cause"], line["group"], line["action"], line["joints"]) == ("position_limit", "arm", "clip", ["joint1"])
    assert line["values"] == [upper + 1e-6] and line["limits"] == [upper] and line["stamp"] == 2 * DT


def test_rate_limit_at_and_past_one_step(spec, stream):
    q = spec.home.copy()
    layer = layer_at(spec, q, stream, arm_velocity_rad_s=1.0)
    step = 1.0 * DT
    arm = arm_of(spec, q) + np.r_[step, np.zeros(6)]
    out = layer.filter(DT, q, GroupCommand(arm, DT), GroupCommand(hand_of(spec, q), DT))
    assert out.position[0] == arm[0] and lines(stream) == []
    arm2 = out.position[spec.arm_slice] + np.r_[step * 1.001, np.zeros(6)]
    out2 = layer.filter(2 * DT, q, GroupCommand(arm2, 2 * DT), GroupCommand(hand_of(spec, q), 2 * DT))
    assert out2.position[0] == pytest.approx(arm[0] + step, abs=1e-15)
    assert [(l["cause"], l["joints"], l["limits"]) for l in lines(stream)] == [("rate_limit", ["joint1"], [1.0])]


def test_torque_limit_at_the_yaml_effort(spec, stream):
    """Hand servo: effort 2 N m at kp 3 N m/rad allows 2/3 rad between command and measurement."""
    q = spec.home.copy()
    layer = layer_at(spec, q, stream, hand_velocity_rad_s=1e3)
    reach = spec.hand.group.effort[5] / spec.hand.group.kp[5]
    k = spec.arm.dof + 5
    q_meas = q.copy()
    q_meas[k] = 0.3                                          # finger_r_joint6 stopped by an object
    hand = hand_of(spec, q).copy()
    hand[5] = 0.3 + reach
    out = layer.filter(DT, q_meas, GroupCommand(arm_of(spec, q), DT), GroupCommand(hand, DT))
    assert out.position[k] == pytest.approx(0.3 + reach, abs=1e-15)
    assert [l["cause"] for l in lines(stream)] == []
    hand[5] = 0.3 + reach + 1e-6
    out = layer.filter(2 * DT, q_meas, GroupCommand(arm_of(spec, q), 2 * DT), GroupCommand(hand, 2 * DT))
    assert out.position[k] == pytest.approx(0.3 + reach, abs=1e-15)
    (line,) = lines(stream)
    assert (line["cause"], line["joints"], line["limits"]) == ("torque_limit", ["finger_r_joint6"], [2.0])


def test_velocity_feedforward_is_clipped(spec, stream):
    q = spec.home.copy()
    layer = layer_at(spec, q, stream, arm_velocity_rad_s=1.0)
    v = np.zeros(7)
    v[3] = -1.5
    out = layer.filter(DT, q, GroupCommand(arm_of(spec, q), DT, v), GroupCommand(hand_of(spec, q), DT))
    assert out.velocity[3] == -1.0
    assert [(l["cause"], l["joints"], l["values"], l["limits"]) for l in lines(stream)] == [
        ("velocity_limit", ["joint4"], [-1.5], [-1.0])]


def test_nan_and_inf_never_reach_the_driver(spec, stream):
    q = spec.home.copy()
    layer = layer_at(spec, q, stream)
    rng = np.random.default_rng(0)
    last = None
    for k in range(1, 200):
        arm = arm_of(spec, q) + rng.normal(scale=1e-4, size=7)
        hand = hand_of(spec, q) + rng.normal(scale=1e-4, size=20)
        if k % 3 == 0:
            arm[rng.integers(7)] = rng.choice([np.nan, np.inf, -np.inf])
        if k % 5 == 0:
            hand[rng.integers(20)] = np.nan
        q_meas = q.copy()
        if k % 7 == 0:
            q_meas[rng.integers(27)] = np.nan                 # a bad sensor reading as well
        out = layer.filter(k * DT, q_meas, GroupCommand(arm, k * DT), GroupCommand(hand, k * DT))
        assert np.isfinite(out.position).all() and np.isfinite(out.velocity).all()
        if k % 5 == 0 and last is not None:
            np.testing.assert_array_equal(out.position[spec.hand_slice], last[spec.hand_slice])   # held
        last = out.position
    refusals = [l for l in lines(stream) if l["cause"] == "non_finite"]
    assert refusals and all(l["action"] == "refuse" for l in refusals)
    assert any(v in ("nan", "inf", "-inf") for l in refusals for v in l["values"])


def run_arm_motion(spec, layer, q, v, n, t0=0.0):
    """Feed arm commands moving every joint at velocity v for n periods (and a constant hand command)."""
    arm = arm_of(spec, q).copy()
    out = []
    for k in range(1, n + 1):
        t = t0 + k * DT
        arm = arm + v * DT
        out.append(layer.filter(t, q, GroupCommand(arm, t), GroupCommand(hand_of(spec, q), t)).position)
    return np.array(out), arm


def test_delayed_arm_commands_stop_within_the_deceleration_bound_then_latch(spec, stream):
    """From 100 ms on, the transport delays every message by 100 ms: the commands keep moving but are stale."""
    q = spec.home.copy()
    a_max = 2.0
    layer = layer_at(spec, q, stream, arm_deceleration_rad_s2=a_max, arm_stale_s=0.025, timeout_s=0.5,
                     torque_limit=False)
    v = np.linspace(-0.8, 0.8, 7)
    moving, _ = run_arm_motion(spec, layer, q, v, 100)
    hand_grip = hand_of(spec, q) + 0.3                          # the hand closes, then goes silent at 400 ms
    outs = []
    for k in range(101, 1200):
        t = k * DT
        sent = t - 0.100                                         # what arrives now was sent 100 ms ago
        arm = arm_of(spec, q) + v * sent
        hand = GroupCommand(hand_grip, t if k < 400 else 0.399)
        outs.append(layer.filter(t, q, GroupCommand(arm, sent), hand).position)
    outs = np.array(outs)
    arm_path = np.vstack([moving[-2:, spec.arm_slice], outs[:, spec.arm_slice]])
    accel = np.diff(arm_path, n=2, axis=0) / DT**2
    assert np.abs(accel).max() <= a_max * (1 + 1e-6)           # bounded deceleration, its start included
    T = 0.8 / a_max
    np.testing.assert_allclose(outs[-1, spec.arm_slice], moving[-1, spec.arm_slice] + v * T / 2, atol=1e-9)
    assert np.abs(np.diff(outs[-100:, spec.arm_slice], axis=0)).max() == 0.0   # at rest
    causes = [l["cause"] for l in lines(stream)]
    assert causes.index("stale_command") < causes.index("watchdog_timeout")
    assert layer.latched == "watchdog_timeout" and layer.stopped
    # the hand kept its last safe (grip) command through the stale phase and the latch
    np.testing.assert_allclose(outs[-1, spec.hand_slice], outs[297, spec.hand_slice], atol=0)
    # a latched stop ignores fresh commands until reset
    t = 1300 * DT
    out = layer.filter(t, q, GroupCommand(arm_of(spec, q) + 0.01, t), GroupCommand(hand_of(spec, q), t)).position
    np.testing.assert_array_equal(out, outs[-1])


def test_stale_arm_resumes_when_commands_return(spec, stream):
    q = spec.home.copy()
    layer = layer_at(spec, q, stream)
    stale = GroupCommand(arm_of(spec, q), 0.0)
    for k in range(1, 40):                                     # 39 ms without a new arm command
        layer.filter(k * DT, q, stale, GroupCommand(hand_of(spec, q), k * DT))
    assert layer.latched is None
    target = arm_of(spec, q) + 5e-4
    out = layer.filter(40 * DT, q, GroupCommand(target, 40 * DT), GroupCommand(hand_of(spec, q), 40 * DT))
    np.testing.assert_allclose(out.position[spec.arm_slice], target, atol=1e-15)


def test_missing_hand_command_holds_and_times_out(spec, stream):
    q = spec.home.copy()
    layer = layer_at(spec, q, stream, hand_stale_s=0.25, timeout_s=0.5)
    for k in range(1, 600):
        t = k * DT
        out = layer.filter(t, q, GroupCommand(arm_of(spec, q), t), None)
        np.testing.assert_array_equal(out.position[spec.hand_slice], hand_of(spec, q))
    records = [(l["cause"], l["group"]) for l in lines(stream)]
    assert records[0] == ("missing_command", "hand") and ("watchdog_timeout", "hand") in records
    timeout = next(l for l in lines(stream) if l["cause"] == "watchdog_timeout")
    assert timeout["stamp"] == pytest.approx(0.501) and timeout["limits"] == [0.5]


def test_estop_brings_a_moving_arm_to_rest_and_keeps_the_grip(spec, stream):
    q = spec.home.copy()
    a_max = 1.0
    layer = layer_at(spec, q, stream, arm_deceleration_rad_s2=a_max, torque_limit=False)
    v = np.full(7, 0.5)
    moving, arm = run_arm_motion(spec, layer, q, v, 50)
    layer.estop(0.050, detail="operator button")
    opening = hand_of(spec, q) - 0.2                           # a hand command that would open the hand
    outs = [layer.filter(0.050 + k * DT, q, GroupCommand(arm + v * k * DT, 0.050 + k * DT),
                         GroupCommand(opening, 0.050 + k * DT)).position for k in range(1, 700)]
    outs = np.array(outs)
    path = np.vstack([moving[-2:, spec.arm_slice], outs[:, spec.arm_slice]])
    assert np.abs(np.diff(path, n=2, axis=0) / DT**2).max() <= a_max * (1 + 1e-6)
    np.testing.assert_allclose(outs[-1, spec.arm_slice], moving[-1, spec.arm_slice] + v * (0.5 / a_max) / 2,
                               atol=1e-9)                     # stopping distance v T / 2, T = v / a_max
    np.testing.assert_array_equal(outs[:, spec.hand_slice], np.broadcast_to(moving[-1, spec.hand_slice],
                                                                            outs[:, spec.hand_slice].shape))
    assert layer.stopped
    estop = lines(stream)[-1]
    assert (estop["cause"], estop["action"], estop["detail"]) == ("estop", "stop", "operator button")


def test_a_persistent_clip_is_logged_once_per_onset(spec, stream):
    q = spec.home.copy()
    q[0] = spec.arm.upper[0]
    layer = layer_at(spec, q, stream)
    beyond = arm_of(spec, q) + np.r_[0.01, np.zeros(6)]
    for k in range(1, 50):
        layer.filter(k * DT, q, GroupCommand(beyond, k * DT), GroupCommand(hand_of(spec, q), k * DT))
    layer.filter(50 * DT, q, GroupCommand(arm_of(spec, q), 50 * DT), GroupCommand(hand_of(spec, q), 50 * DT))
    layer.filter(51 * DT, q, GroupCommand(beyond, 51 * DT), GroupCommand(hand_of(spec, q), 51 * DT))
    assert [(l["cause"], l["stamp"]) for l in lines(stream)] == [("position_limit", DT), ("position_limit", 51 * DT)]


def test_log_to_a_file(spec, tmp_path):
    path = tmp_path / "interventions.jsonl"
    log = InterventionLog(path)
    layer = SafetyLayer(spec, SafetyConfig(period_s=DT), log)
    layer.start(spec.home, 0.0)
    layer.estop(0.0, detail="test")
    log.close()
    (line,) = [json.loads(s) for s in path.read_text().splitlines()]
    assert line["cause"] == "estop" and set(line) >= {"stamp", "cause", "group", "action", "joints", "values", "limits"}


def test_a_command_jumping_past_a_limit_is_refused_and_the_arm_stops_in_closed_form(spec, stream):
    """Every joint moves at v; at 50 ms the command of joint2 jumps 0.5 rad past its lower limit (the
    beyond-limit fault): refused, the arm follows the stop from its last safe position and velocity,
    q_last + v (s - s^2 / 2T), T = max|v| / a, and rests at q_last + v T / 2 within its limits."""
    q = spec.home.copy()
    a_max = 2.0
    layer = layer_at(spec, q, stream, arm_deceleration_rad_s2=a_max, torque_limit=False)
    v = np.linspace(-0.4, 0.4, 7)
    moving, arm = run_arm_motion(spec, layer, q, v, 50)
    q_last = moving[-1, spec.arm_slice]
    np.testing.assert_allclose(q_last, arm_of(spec, q) + 50 * DT * v, atol=1e-12)   # followed until then
    T = 0.4 / a_max
    outs, vels = [], []
    for k in range(1, 400):
        t = 0.050 + k * DT
        bad = arm + v * k * DT
        bad[1] = spec.arm.lower[1] - 0.5
        o = layer.filter(t, q, GroupCommand(bad, t, v), GroupCommand(hand_of(spec, q), t))
        outs.append(o.position[spec.arm_slice])
        vels.append(o.velocity[spec.arm_slice])
        s = min(k * DT, T)
        np.testing.assert_allclose(outs[-1], q_last + v * (s - s * s / (2 * T)), atol=1e-12)
    outs, vels = np.array(outs), np.array(vels)
    np.testing.assert_allclose(outs[-1], q_last + v * T / 2, atol=1e-12)
    assert np.abs(vels[int(round(T / DT)):]).max() < 1e-12                     # velocity zero after the ramp
    assert np.all((outs >= spec.arm.lower) & (outs <= spec.arm.upper))
    (line,) = lines(stream)                                                    # logged once, at its onset
    assert (line["cause"], line["group"], line["action"], line["joints"]) == ("position_limit", "arm", "refuse", ["joint2"])
    assert line["values"] == [spec.arm.lower[1] - 0.5] and line["limits"] == [spec.arm.lower[1]]
    assert line["stamp"] == pytest.approx(0.051)
    t = 0.5                                                                    # an in-limit command resumes
    back = outs[-1] + 1e-4
    out = layer.filter(t, q, GroupCommand(back, t), GroupCommand(hand_of(spec, q), t)).position
    np.testing.assert_allclose(out[spec.arm_slice], back, atol=1e-15)


def test_a_trajectory_crossing_a_limit_is_clipped_within_the_tolerance_then_refused(spec, stream):
    """joint1 is commanded at 0.5 rad/s through its upper limit: the output is min(command, upper) (clip
    within `limit_tolerance_rad`), then, with the command further out, refused: it holds at the limit,
    the last in-limit command, with zero velocity; a hand command past its limit is refused and held."""
    upper, tol, c = spec.arm.upper[0], 0.02, 0.5
    q = spec.home.copy()
    q[0] = upper - 0.01
    layer = layer_at(spec, q, stream, torque_limit=False, limit_tolerance_rad=tol)
    arm = arm_of(spec, q).copy()
    refused_at = None
    for k in range(1, 121):                                     # 60 mrad: past the limit by 50 mrad
        t = k * DT
        arm[0] = q[0] + c * t
        out = layer.filter(t, q, GroupCommand(arm, t), GroupCommand(hand_of(spec, q), t))
        assert out.position[0] == pytest.approx(min(q[0] + c * t, upper), abs=1e-12)
        if refused_at is None and arm[0] - upper > tol:
            refused_at = t
        if refused_at is not None:
            assert out.velocity[0] == 0.0 and out.position[0] == upper
    causes = [(l["cause"], l["action"], l["stamp"]) for l in lines(stream)]
    assert causes == [("position_limit", "clip", pytest.approx(0.021)),
                      ("position_limit", "refuse", pytest.approx(refused_at))]
    hand = hand_of(spec, q).copy()
    hand[3] = spec.hand.group.upper[3] + 2 * tol
    out = layer.filter(0.2, q, GroupCommand(arm_of(spec, q), 0.2), GroupCommand(hand, 0.2))
    np.testing.assert_array_equal(out.position[spec.hand_slice], hand_of(spec, q))
