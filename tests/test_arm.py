"""Arm modules behind the two-signal interface: hysteresis table, reach/engage/freeze, lift, timer baseline."""

from __future__ import annotations

import numpy as np
import pytest

from bgr.arm import (ArmCommand, ArmInput, Phase, TimerArm, TimerArmConfig, TrainingArm, TrainingArmConfig,
                     next_phase)
from bgr.geometry import quat_to_mat

R, L = int(Phase.REACH), int(Phase.LIFT)

# (phase before, score, phase after) with lo = 0.4, hi = 0.6.
HYSTERESIS = [
    (R, 0.00, R), (R, 0.39, R), (R, 0.40, R), (R, 0.50, R), (R, 0.60, R), (R, 0.61, L), (R, 1.00, L),
    (L, 1.00, L), (L, 0.61, L), (L, 0.60, L), (L, 0.50, L), (L, 0.40, L), (L, 0.39, R), (L, 0.00, R),
]


@pytest.mark.parametrize("before,score,after", HYSTERESIS)
def test_next_phase_hysteresis_table(before, score, after):
    assert next_phase(np.array([before]), np.array([score]), 0.4, 0.6)[0] == after


def test_next_phase_batched_sequence_is_reversible():
    scores = [0.5, 0.7, 0.5, 0.45, 0.3, 0.55, 0.65, 0.1]
    want = [R, L, L, L, R, R, L, R]
    phase = np.array([R])
    got = []
    for s in scores:
        phase = next_phase(phase, np.array([s]), 0.4, 0.6)
        got.append(int(phase[0]))
    assert got == want
    batch = next_phase(np.array([b for b, _, _ in HYSTERESIS]), np.array([s for _, s, _ in HYSTERESIS]), 0.4, 0.6)
    np.testing.assert_array_equal(batch, [a for _, _, a in HYSTERESIS])
    with pytest.raises(ValueError, match="lo < hi"):
        next_phase(np.array([R]), np.array([0.5]), 0.6, 0.4)


def _input(palm_pos, obj, score, time) -> ArmInput:
    palm_pos = np.atleast_2d(np.asarray(palm_pos, dtype=float))
    N = palm_pos.shape[0]
    pose = np.concatenate([palm_pos, np.tile([0.0, 1.0, 0.0, 0.0], (N, 1))], axis=1)
    return ArmInput(pose, np.atleast_2d(obj), np.broadcast_to(score, (N,)), np.broadcast_to(time, (N,)))


def test_training_arm_reach_engage_freeze_lift_and_return():
    # The distance rule alone (stall_distance 0): world 1's palm stands still short of its target.
    cfg = TrainingArmConfig(reach_offset=(0.0, 0.0, 0.06), engage_distance=0.02, stall_distance=0.0, table_z=0.05,
                            h_lift=0.2)
    arm = TrainingArm(2, cfg)
    obj = np.array([[0.5, 0.1, 0.08], [0.6, -0.1, 0.08]])
    far = obj + [0.0, 0.0, 0.4]
    arm.reset(None, _input(far, obj, 0.0, 0.0))
    cmd = arm.act(_input(far, obj, 0.9, 0.1))          # high score before engaging: still reaching
    assert isinstance(cmd, ArmCommand)
    np.testing.assert_array_equal(cmd.engage, [False, False])
    np.testing.assert_array_equal(arm.phase, [R, R])
    np.testing.assert_allclose(cmd.palm_target[:, :3], obj + [0.0, 0.0, 0.06])
    # Palm facing down: the palm frame's +z maps to world -z.
    np.testing.assert_allclose(quat_to_mat(cmd.palm_target[:, 3:])[:, :, 2], [[0, 0, -1]] * 2, atol=1e-12)
    reach = obj + [0.0, 0.0, 0.06]
    palm = reach + [[0.0, 0.015, 0.0], [0.0, 0.025, 0.0]]  # world 0 within 2 cm, world 1 not
    cmd = arm.act(_input(palm, obj, 0.0, 0.2))
    np.testing.assert_array_equal(cmd.engage, [True, False])
    # Object moves (e.g. lifted or pushed): world 0's target stays frozen, world 1 tracks it.
    moved = obj + [0.03, 0.0, 0.05]
    cmd = arm.act(_input(palm, moved, 0.5, 0.3))
    np.testing.assert_allclose(cmd.palm_target[0, :3], reach[0])
    np.testing.assert_allclose(cmd.palm_target[1, :3], moved[1] + [0.0, 0.0, 0.06])
    np.testing.assert_array_equal(cmd.engage, [True, False])        # stays engaged
    cmd = arm.act(_input(palm, moved, 0.7, 0.4))        # score > hi: world 0 lifts
    np.testing.assert_array_equal(arm.phase, [L, R])
    np.testing.assert_allclose(cmd.palm_target[0, :3], [reach[0, 0], reach[0, 1], 0.25])
    cmd = arm.act(_input(palm, moved, 0.5, 0.5))        # inside the band: keeps lifting
    assert arm.phase[0] == L
    cmd = arm.act(_input(palm, moved, 0.2, 0.6))        # score < lo: back to the frozen reach pose
    assert arm.phase[0] == R
    np.testing.assert_allclose(cmd.palm_target[0, :3], reach[0])
    np.testing.assert_array_equal(cmd.engage, [True, False])
    # Reset of world 0 only.
    arm.reset([0], _input(palm, moved, 0.0, 0.0))
    assert not arm.engaged[0] and arm.phase[0] == R


def test_training_arm_per_world_reach_offset_and_input_validation():
    arm = TrainingArm(3)
    obj = np.zeros((3, 3))
    arm.set_reach_offset([1, 2], [[0.0, 0.01, 0.05], [0.02, 0.0, 0.07]])
    cmd = arm.act(_input(np.ones((3, 3)), obj, 0.0, 0.0))
    np.testing.assert_allclose(cmd.palm_target[:, :3], [[0, 0, 0.06], [0, 0.01, 0.05], [0.02, 0, 0.07]])
    with pytest.raises(ValueError, match="ArmInput has 2 worlds"):
        arm.act(_input(np.ones((2, 3)), np.zeros((2, 3)), 0.0, 0.0))
    with pytest.raises(ValueError, match=r"object_estimate: expected shape \(N, 3\)"):
        ArmInput(np.zeros((3, 7)), np.zeros((3, 2)), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="gamma_lo < gamma_hi"):
        TrainingArmConfig(gamma_lo=0.7, gamma_hi=0.6)
    with pytest.raises(TypeError, match="TrainingArmConfig"):
        TrainingArm(2, TimerArmConfig())


def test_timer_arm_lifts_exactly_after_delay_and_ignores_score():
    arm = TimerArm(1, TimerArmConfig(lift_delay=5.0, table_z=0.0, h_lift=0.2))
    obj = np.array([[0.5, 0.0, 0.05]])
    reach = obj + [0.0, 0.0, 0.06]
    arm.reset(None, _input(reach + 1.0, obj, 0.0, 0.0))
    t_engage = 1.2345
    cmd = arm.act(_input(reach, obj, 1.0, t_engage))        # engages; score 1 does not lift
    assert cmd.engage[0] and arm.phase[0] == R
    dt = 0.084
    times = t_engage + np.arange(1, 70) * dt
    phases = []
    for t in times:
        arm.act(_input(reach, obj, 0.0 if t > t_engage + 3 else 1.0, t))
        phases.append(int(arm.phase[0]))
    phases = np.array(phases)
    first = int(np.argmax(phases == L))
    assert times[first] >= t_engage + 5.0 > times[first - 1]
    assert np.all(phases[first:] == L) and np.all(phases[:first] == R)     # score 0 does not bring it back
    cmd = arm.act(_input(reach, obj, 0.0, t_engage + 5.0))
    np.testing.assert_allclose(cmd.palm_target[0, :3], [reach[0, 0], reach[0, 1], 0.2])
    # Exact boundary: just before the delay it reaches, at the delay it lifts.
    arm.reset(None, _input(reach, obj, 0.0, 0.0))
    arm.act(_input(reach, obj, 0.0, 2.0))
    arm.act(_input(reach, obj, 0.0, 7.0 - 1e-9))
    assert arm.phase[0] == R
    arm.act(_input(reach, obj, 0.0, 7.0))
    assert arm.phase[0] == L


def test_a_palm_stopped_short_of_its_target_engages_after_the_stall_time_and_holds_there():
    """Guarded reach: a palm blocked 5 cm above its target (a tall object's top) engages once it has moved
    slower than stall_speed for stall_time, with the target frozen where the palm stopped; a palm still
    moving at 2 cm/s, or stopped farther than stall_distance, does not engage."""
    cfg = TrainingArmConfig(reach_offset=(0.0, 0.0, 0.06), engage_distance=0.02, stall_distance=0.08,
                            stall_speed=0.01, stall_time=0.3, table_z=0.05, h_lift=0.2)
    arm = TrainingArm(3, cfg)
    obj = np.array([[0.5, 0.0, 0.08]] * 3)
    reach = obj + [0.0, 0.0, 0.06]
    start = reach + [[0.0, 0.0, 0.05], [0.0, 0.0, 0.06], [0.0, 0.0, 0.10]]
    arm.reset(None, _input(start, obj, 0.0, 0.0))
    dt = 0.084
    engaged_at = [None] * 3
    for k in range(12):
        t = k * dt
        palm = start + [[0.0, 0.0, 0.0], [0.0, 0.0, -0.02 * t], [0.0, 0.0, 0.0]]   # world 1 creeps down at 2 cm/s
        cmd = arm.act(_input(palm, obj, 0.0, t))
        for i in range(3):
            if cmd.engage[i] and engaged_at[i] is None:
                engaged_at[i] = t
    # World 0 stood still from t = 0: the first step at least 0.3 s after its first (still) interval began.
    assert engaged_at[0] == pytest.approx(4 * dt)
    np.testing.assert_allclose(arm.frozen_target[0, :3], start[0])
    assert engaged_at[1] is None and engaged_at[2] is None
    # Lifting starts from the blocked pose: the lift target keeps its x, y.
    cmd = arm.act(_input(start, obj, 0.9, 12 * dt))
    np.testing.assert_allclose(cmd.palm_target[0, :3], [0.5, 0.0, 0.25])


def test_stall_rule_parameters_are_validated():
    for name in ("stall_distance", "stall_speed", "stall_time"):
        with pytest.raises(ValueError, match=name):
            TrainingArmConfig(**{name: -0.1})


def test_approach_height_reaches_above_the_target_first_then_descends_and_engages():
    """approach_height 5 cm: the target is the point 5 cm above the reach target until the palm is within
    engage_distance of it; neither the distance rule nor the stall rule engages before (a palm that stops
    2 cm above the reach target on its way, or hovers above it, does not); then the reach target itself,
    and the usual engage there. approach_height 0 gives the training arm's targets unchanged."""
    base = dict(reach_offset=(0.0, 0.0, 0.06), engage_distance=0.02, stall_distance=0.08, stall_speed=0.01,
                stall_time=0.3, table_z=0.05, h_lift=0.2)
    arm, plain = TrainingArm(1, TrainingArmConfig(**base, approach_height=0.05)), TrainingArm(1, TrainingArmConfig(**base))
    obj = np.array([[0.5, 0.0, 0.08]])
    reach = obj + [0.0, 0.0, 0.06]
    above = reach + [0.0, 0.0, 0.05]
    dt = 0.084
    # The palm comes in low from the side, stops 1.5 cm above the reach target for 1 s (inside engage and
    # stall distance of it), stops 2.5 cm beside the point above for 1 s (inside stall distance of the
    # reach target), then arrives above and descends.
    path = [reach + [0.10, 0.0, 0.02]] * 2 + [reach + [0.0, 0.0, 0.015]] * 12 + [above + [0.025, 0, 0]] * 12 + \
        [above - [0.0, 0.0, 0.012 * k] for k in range(4)]
    arm.reset(None, _input(path[0], obj, 0.0, 0.0))
    plain.reset(None, _input(path[0], obj, 0.0, 0.0))
    for k, palm in enumerate(path):
        inp = _input(palm, obj, 0.0, k * dt)
        cmd, ref = arm.act(inp), plain.act(inp)
        if k < 26:                                        # not yet above: the target is the point above
            np.testing.assert_allclose(cmd.palm_target[0, :3], above[0])
            assert not cmd.engage[0]
            if k >= 2:
                assert ref.engage[0]                      # the training arm engages there (distance rule)
        elif k < len(path) - 1:                           # above, then descending: the reach target, not engaged
            np.testing.assert_allclose(cmd.palm_target[0, :3], reach[0])
            assert not cmd.engage[0]
    assert cmd.engage[0]                                  # within 2 cm of the reach target (1.4 cm above it)
    np.testing.assert_allclose(arm.frozen_target[0, :3], reach[0])
    with pytest.raises(ValueError, match="approach_height"):
        TrainingArmConfig(approach_height=-0.01)
