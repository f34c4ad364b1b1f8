"""Deployment arm modules (bgr.arm.deploy, bgr.arm.target): phase sequences on scripted readings, geometry of the
targets against closed forms, and the evaluation monitors (bgr.arm_eval) against hand-computed figures."""

from __future__ import annotations

import numpy as np
import pytest

from bgr.arm.deploy import (BulbPhase, LightbulbArm, LightbulbConfig, PickPlaceArm, PickPlaceConfig, PickPlacePhase,
                            TrackingArm, yaw_about)
from bgr.arm.fsm import Phase, TrainingArmConfig
from bgr.arm.interface import ArmInput
from bgr.arm.target import ScriptedTargetSource, TargetSource
from bgr.arm_eval import ArmEval, BulbMonitor, JerkMonitor, PlaceMonitor, peak_jerk
from bgr.tasks.scenes import ObstacleLayout, draw_obstacle_poses

DOWN = (0.0, 1.0, 0.0, 0.0)
GEOM = TrainingArmConfig(reach_offset=(0.0, 0.0, 0.0), palm_quat=DOWN, h_lift=0.2)


def reading(palm, est, score, t) -> ArmInput:
    N = len(palm)
    return ArmInput(palm, est, np.full(N, float(score)), np.full(N, float(t)))


def run(arm, est, score_of, steps: int, dt: float = 0.1, observe=None):
    """Drive `arm` with a palm that sits on its last target; score_of(engage) -> score. Returns the commands."""
    N = arm.num_envs
    palm = np.tile([0.5, 0.0, 0.3, *DOWN], (N, 1))
    arm.reset(None, reading(palm, est, 0.0, 0.0))
    cmds, score = [], 0.0
    for k in range(steps):
        if observe is not None:
            observe(k, palm)
        cmd = arm.act(reading(palm, est, score, k * dt))
        cmds.append((cmd, arm.phase.copy()))
        palm = cmd.palm_target.copy()
        score = score_of(cmd.engage)
    return cmds


def test_yaw_about_keeps_the_distance_to_the_axis_and_turns_the_heading():
    pose = np.array([[0.6, 0.1, 0.2, *DOWN]])
    axis = np.array([[0.5, 0.1]])
    out = yaw_about(pose, axis, np.array([np.pi / 2]))
    np.testing.assert_allclose(out[0, :3], [0.5, 0.2, 0.2], atol=1e-12)      # (0.1, 0) turned a quarter: (0, 0.1)
    back = yaw_about(out, axis, np.array([-np.pi / 2]))
    np.testing.assert_allclose(back, pose, atol=1e-12)
    full = yaw_about(pose, axis, np.array([2 * np.pi]))
    np.testing.assert_allclose(full[0, :3], pose[0, :3], atol=1e-12)


def test_scripted_source_serves_places_and_prefers_what_it_saw():
    src = ScriptedTargetSource(2)
    assert isinstance(src, TargetSource)
    est = np.array([[0.5, 0.0, 0.05], [0.6, 0.1, 0.05]])
    inp = reading(np.tile([0.5, 0, 0.3, *DOWN], (2, 1)), est, 0.0, 0.0)
    with pytest.raises(RuntimeError, match="set_place"):
        src.targets(inp)
    src.set_place([0, 1], [[0.4, 0.1, 0.05], [0.45, -0.1, 0.05]])
    np.testing.assert_array_equal(src.targets(inp).object, est)
    src.observe([1], [[0.61, 0.12, 0.2]])
    np.testing.assert_array_equal(src.targets(inp).object, [[0.5, 0.0, 0.05], [0.61, 0.12, 0.2]])


def _carried_object(arm, src, est, floor=None):
    """observe() hook of `run`: the source's camera sees the object top at the palm while the hand holds it
    (reach offset 0), never below its pick height (the table); else where it was left."""
    obj = est.copy()

    def observe(k, palm):
        held = arm.engaged & arm.lifting
        obj[held] = palm[held, :3]
        obj[:, 2] = np.maximum(obj[:, 2], est[:, 2])
        if floor is not None:
            palm[:, 2] = np.maximum(palm[:, 2], floor)
        src.observe([0], obj)
    return obj, observe


def test_pick_place_runs_its_phases_in_order_and_sets_the_object_down_on_the_place():
    src = ScriptedTargetSource(1)
    src.set_place([0], [[0.40, 0.10, 0.05]])
    pp = PickPlaceConfig(hold_s=0.5, release_s=0.3, lower_speed=0.05)
    arm = PickPlaceArm(1, GEOM, src, pp)
    est = np.array([[0.55, 0.0, 0.05]])
    obj, observe = _carried_object(arm, src, est)
    dt = 0.1
    cmds = run(arm, est, lambda engage: 0.9 if engage[0] else 0.1, 120, dt=dt, observe=observe)
    phases = [int(p[0]) for _, p in cmds]
    order = [ph for i, ph in enumerate(phases) if i == 0 or ph != phases[i - 1]]
    assert order == [int(p) for p in PickPlacePhase]
    engage = np.array([c.engage[0] for c, _ in cmds])
    released = np.array(phases) >= PickPlacePhase.RELEASE
    assert not engage[released].any() and engage[np.isin(phases, (PickPlacePhase.CARRY, PickPlacePhase.SETTLE))].all()
    # The object was held at the estimate (palm offset 0): it is let go over the place position, at the
    # height it was picked at (the table stopped it), the palm no lower than one descent step below.
    first_release = int(np.argmax(released))
    at_release = cmds[first_release][0].palm_target[0]
    np.testing.assert_allclose(at_release[:2], [0.40, 0.10], atol=1e-12)
    assert 0.05 - pp.lower_speed * dt - 1e-12 <= at_release[2] <= 0.05 + pp.rest_tol
    np.testing.assert_allclose(obj[0], [0.40, 0.10, 0.05], atol=1e-12)
    # The hand stays closed and the palm still for settle_s after the touch-down.
    settle = [c.palm_target[0] for c, p in cmds if p[0] == PickPlacePhase.SETTLE]
    assert len(settle) >= round(pp.settle_s / dt) and np.ptp(np.array(settle), axis=0).max() == 0
    assert arm.done[0]


def test_pick_place_sets_down_where_the_palm_is_blocked_without_a_camera():
    src = ScriptedTargetSource(1)       # never observes: the object height says nothing, the palm's lag does
    src.set_place([0], [[0.40, 0.10, 0.05]])
    pp = PickPlaceConfig(hold_s=0.3, lower_speed=0.1, stall_lag=0.03)
    arm = PickPlaceArm(1, GEOM, src, pp)
    est = np.array([[0.55, 0.0, 0.05]])

    def block(k, palm):                 # something 12 cm above the table stops the palm on the way down
        if arm.phase[0] == PickPlacePhase.LOWER:
            palm[:, 2] = np.maximum(palm[:, 2], 0.12)
    cmds = run(arm, est, lambda engage: 0.9 if engage[0] else 0.1, 80, observe=block)
    lowered = [c.palm_target[0, 2] for c, p in cmds if p[0] == PickPlacePhase.LOWER]
    settle = [c.palm_target[0] for c, p in cmds if p[0] == PickPlacePhase.SETTLE]
    assert settle and settle[0][2] == pytest.approx(0.12)           # held where it was blocked
    assert 0.12 - lowered[-1] <= pp.stall_lag + pp.lower_speed * 0.1 + 1e-12


def test_pick_place_goes_back_to_the_grasp_when_the_score_drops():
    src = ScriptedTargetSource(1)
    src.set_place([0], [[0.40, 0.10, 0.05]])
    arm = PickPlaceArm(1, GEOM, src, PickPlaceConfig(hold_s=5.0))
    est = np.array([[0.55, 0.0, 0.05]])
    scores = iter([0.1, 0.9, 0.9, 0.9, 0.1, 0.1])
    cmds = run(arm, est, lambda engage: next(scores, 0.1), 6)
    phases = [int(p[0]) for _, p in cmds]
    assert PickPlacePhase.LIFT in phases and phases[-1] == PickPlacePhase.REACH


def test_tracking_lets_go_of_an_unheld_grasp_when_the_object_moves_away():
    arm = TrackingArm(2, GEOM)
    palm = np.tile([0.55, 0.0, 0.05, *DOWN], (2, 1))
    est = np.array([[0.55, 0.0, 0.05], [0.55, 0.0, 0.05]])
    arm.reset(None, reading(palm, est, 0.0, 0.0))
    assert arm.act(reading(palm, est, 0.0, 0.0)).engage.all()          # on target: engaged
    moved = est + [[0.05, 0.0, 0.0], [0.02, 0.0, 0.0]]                  # beyond / within retarget_distance (3 cm)
    cmd = arm.act(reading(palm, moved, 0.0, 0.1))
    assert cmd.engage.tolist() == [False, True]
    np.testing.assert_allclose(cmd.palm_target[0, :3], moved[0])        # follows the new estimate
    held = TrackingArm(1, GEOM)
    held.reset(None, reading(palm[:1], est[:1], 0.0, 0.0))
    held.act(reading(palm[:1], est[:1], 0.0, 0.0))
    held.act(reading(palm[:1], est[:1], 0.9, 0.1))                       # held: LIFT
    assert held.phase[0] == Phase.LIFT
    assert held.act(reading(palm[:1], est[:1] + [0.05, 0, 0], 0.9, 0.2)).engage[0]   # a held object is kept


def test_lightbulb_turns_about_the_bulb_repetition_times_then_is_done():
    cfg = LightbulbConfig(angle=np.pi / 4, repetitions=3, rate=1.0, release_s=0.2)
    arm = LightbulbArm(1, TrainingArmConfig(reach_offset=(0.04, 0.0, 0.0), palm_quat=DOWN, h_lift=0.2), cfg)
    est = np.array([[0.55, 0.0, 0.05]])
    cmds = run(arm, est, lambda engage: 0.9 if engage[0] else 0.1, 120, dt=0.05)
    assert arm.strokes[0] == 3 and arm.done[0]
    rotating = [c.palm_target[0] for c, p in cmds if p[0] == BulbPhase.ROTATE]
    radius = [np.hypot(*(t[:2] - est[0, :2])) for t in rotating]
    np.testing.assert_allclose(radius, 0.04, atol=1e-12)                # the palm circles the bulb's axis
    phases = [int(p[0]) for _, p in cmds]
    engage = np.array([c.engage[0] for c, _ in cmds])
    assert not engage[np.isin(phases, (BulbPhase.RELEASE, BulbPhase.RETURN, BulbPhase.DESCEND))].any()


def test_peak_jerk_of_a_cubic_is_six_times_its_coefficient():
    dt = 0.004
    t = dt * np.arange(50)
    q = (2.5 * t ** 3)[None, :, None]
    assert peak_jerk(q, dt)[0] == pytest.approx(15.0, rel=1e-6)
    mon = JerkMonitor(1, dt)                       # fed in chunks, the same peak as in one piece
    for a in range(0, 50, 7):
        mon.update(q[:, a:a + 7], np.array([True]))
    assert mon.peak[0] == pytest.approx(15.0, rel=1e-6)


def test_bulb_monitor_counts_strokes_that_turned_the_bulb_enough():
    mon = BulbMonitor(1, angle=0.8, min_fraction=0.5, required=2)
    mon.reset([0], np.array([3.0]))
    yaw = 3.0
    for turn in (0.6, 0.2, 0.7):                  # ok, too little, ok -> 2 rotations, longest run 1
        for k in range(4):
            yaw = np.angle(np.exp(1j * (yaw + turn / 4)))    # wraps past pi
            mon.update(np.array([yaw]), np.array([True]), np.array([False]), np.array([True]))
        mon.update(np.array([yaw]), np.array([False]), np.array([False]), np.array([True]))
    rec = mon.record(0)
    np.testing.assert_allclose(rec["stroke_turns_rad"], [0.6, 0.2, 0.7], atol=1e-12)
    assert rec["rotations_completed"] == 2 and rec["consecutive_rotations"] == 1 and not rec["task_success"]


def test_place_monitor_needs_release_rest_within_radius_and_settling():
    mon = PlaceMonitor(2, radius=0.03, settle_s=0.5)
    mon.reset([0, 1], np.array([[0.4, 0.1, 0.02], [0.4, 0.1, 0.02]]))
    obj = np.array([[0.42, 0.1, 0.02], [0.45, 0.1, 0.02]])            # 2 cm and 5 cm off
    for t in (1.0, 1.2, 1.6):
        mon.update(np.full(2, t), obj, np.array([False, False]), np.array([True, True]), np.array([True, True]))
    assert mon.finished.all()
    assert mon.record(0)["placed"] and not mon.record(1)["placed"]


def test_place_monitor_records_where_the_object_was_when_the_hand_let_go():
    mon = PlaceMonitor(1, radius=0.03)
    mon.reset([0], np.array([[0.4, 0.1, 0.02]]))
    on = np.array([True])
    steps = [(0.0, [0.3, 0.1, 0.2], True), (0.1, [0.41, 0.1, 0.02], True),     # carried, set down 1 cm off
             (0.2, [0.45, 0.1, 0.02], False), (0.3, [0.48, 0.1, 0.02], False)]  # let go: pushed away
    for t, pos, engage in steps:
        mon.update(np.full(1, t), np.array([pos]), np.array([engage]), np.array([False]), on)
    rec = mon.record(0)
    assert rec["release_error_m"] == pytest.approx(0.01)       # the last step in the hand: set down 1 cm off
    assert rec["place_error_m"] == pytest.approx(0.08)


def test_obstacle_draw_stays_within_the_jitter_of_its_offsets():
    layout = ObstacleLayout()
    rng = np.random.default_rng(0)
    for _ in range(20):
        poses = draw_obstacle_poses(rng, (0.5, 0.05), layout, 0.0)
        nominal = np.array(layout.offsets) + [0.5, 0.05, 0.0]
        assert np.abs(poses[:, :3] - nominal).max() <= layout.jitter
        np.testing.assert_array_equal(poses[:, 3:], np.tile([1.0, 0, 0, 0], (3, 1)))


def test_arm_eval_refuses_what_it_cannot_run():
    with pytest.raises(ValueError, match="arm"):
        ArmEval(arm="juggle")
    with pytest.raises(ValueError, match="bulb"):
        ArmEval(arm="lightbulb", scene="table")
    with pytest.raises(ValueError, match="scene"):
        ArmEval(scene="kitchen")
    with pytest.raises(ValueError, match="Ruckig"):
        ArmEval(arm="pick-place", smooth_arm=False)
    assert ArmEval(arm="track").smoothed and not ArmEval(arm="fsm").smoothed and ArmEval(smooth_arm=True).smoothed


def test_results_tell_the_modules_goal_from_the_grasp_protocol():
    from bgr.arm_eval import task_goal
    from bgr.tasks.grasp_lift.evaluation import arm_rows, grasped_label
    pp = ArmEval("pick-place")
    assert "3 cm" in task_goal(pp) and "released" in task_goal(pp)
    summary = {"arm_eval": {"arm_module": "pick-place", "arm_controller": "dls", "scene": "table",
                            "arm_smoothing": True, "task_success": 0.5, "task_goal": task_goal(pp), "placed": 0.5,
                            "place_error_m_median": 0.04, "within_radius_at_release": 0.9,
                            "release_error_m_median": 0.01, "arm_obstacle_contact_rate": 0.0}}
    assert grasped_label(summary) == "objects grasped (grasp protocol, not the module's goal)"
    rows = dict(arm_rows(summary))
    assert task_goal(pp) in rows["task success"] and rows["within 3 cm when the hand let go"].startswith("90.0 %")
    summary["arm_eval"]["arm_module"] = "track"
    assert grasped_label(summary) == "objects grasped"
