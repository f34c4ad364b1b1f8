"""The task registry and the grasp-and-lift terms as pure functions, against closed-form values."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bgr.errors import BgrError
from bgr.tasks import registry
from bgr.tasks.grasp_lift import TASK, Frame, GraspLiftConfig, observations, rewards, terminations
from bgr.tasks.registry import Task, UnknownTaskError, get_task, register_task, task_names

TABLE_Z = 0.40


def frame(object_pos, goal=None, z_rest=None, flags=None, faults=None, palm_pose=None, hand_q=None,
          contact_weights=(1.0,)) -> Frame:
    """A Frame of N worlds with the given object positions (identity orientation, at rest)."""
    pos = np.atleast_2d(np.asarray(object_pos, dtype=float))
    n = len(pos)
    pose = np.concatenate([pos, np.tile([1.0, 0, 0, 0], (n, 1))], axis=1)
    w = np.asarray(contact_weights, dtype=float)
    return Frame(flags=np.zeros((n, len(w)), bool) if flags is None else np.asarray(flags, bool),
                 object_pose=pose, object_vel=np.zeros((n, 6)),
                 palm_pose=np.tile([0.0, 0, 1, 1, 0, 0, 0], (n, 1)) if palm_pose is None else np.asarray(palm_pose),
                 hand_q=np.zeros((n, 2)) if hand_q is None else np.asarray(hand_q, dtype=float),
                 faults=np.zeros(n, bool) if faults is None else np.asarray(faults, bool),
                 goal=pos.copy() if goal is None else np.asarray(goal, dtype=float),
                 z_rest=pos[:, 2].copy() if z_rest is None else np.asarray(z_rest, dtype=float),
                 table_z=TABLE_Z, contact_weights=w)


# ------------------------------------------------------------------ registry
def test_grasp_lift_is_registered_by_name():
    assert "grasp_lift" in task_names()
    assert get_task("grasp_lift") is TASK
    assert TASK.config is GraspLiftConfig
    assert set(TASK.rewards) == {"coverage", "height", "hold"}
    assert set(TASK.terminations) == {"physics_fault", "fell"}


def test_an_unknown_task_is_a_user_error_naming_the_known_ones():
    with pytest.raises(UnknownTaskError) as err:
        get_task("pick_place")
    assert isinstance(err.value, BgrError)
    assert str(err.value) == f"unknown task 'pick_place'; expected one of: {', '.join(task_names())}"
    assert "grasp_lift" in str(err.value)


def test_a_second_task_registers_without_editing_the_registry(monkeypatch):
    monkeypatch.setattr(registry, "_TASKS", dict(registry._TASKS))      # leave the real registry as it was
    lift_only = replace(TASK, name="lift_only", summary="height reward only", rewards={"height": rewards.height_term},
                        reward_weights=lambda cfg: {"height": 1.0})
    assert register_task(lift_only) is lift_only
    assert get_task("lift_only") is lift_only and "lift_only" in task_names()
    with pytest.raises(ValueError, match="a task named 'lift_only' is already registered"):
        register_task(replace(lift_only, summary="another"))
    with pytest.raises(TypeError, match="expected a bgr.tasks.registry.Task"):
        register_task("lift_only")


# ------------------------------------------------------------------ rewards
def test_height_reward_at_known_heights_is_the_lift_clipped_to_the_cap():
    cfg = GraspLiftConfig()                      # height_cap 0.15 m
    z_rest = 0.43
    lift = np.array([-0.01, 0.0, 0.05, 0.15, 0.30])
    f = frame(np.stack([np.full(5, 0.5), np.zeros(5), z_rest + lift], axis=1), z_rest=np.full(5, z_rest))
    np.testing.assert_allclose(rewards.height_term(f, cfg), [0.0, 0.0, 0.05, 0.15, 0.15], atol=1e-12)


def test_hold_reward_is_one_inside_the_tolerance_ball_only():
    cfg = GraspLiftConfig()                      # hold_tolerance 0.05 m
    goal = np.array([0.5, 0.0, 0.6])
    offsets = np.array([[0, 0, 0], [0.049, 0, 0], [0, 0.03, -0.04 + 1e-6], [0, 0.03, -0.04 - 1e-6], [0, 0, 0.051]])
    f = frame(goal + offsets, goal=np.tile(goal, (5, 1)))
    np.testing.assert_array_equal(rewards.hold_term(f, cfg), [1.0, 1.0, 1.0, 0.0, 0.0])


def test_coverage_is_the_weighted_count_of_touching_links():
    f = frame([[0.5, 0, 0.45], [0.5, 0, 0.45]], flags=[[True, False, True], [False, False, False]],
              contact_weights=(0.5, 2.0, 0.25))
    np.testing.assert_allclose(rewards.coverage_term(f, GraspLiftConfig()), [0.75, 0.0])


def test_total_reward_is_the_control_period_times_the_weighted_sum_and_zero_when_faulted():
    cfg, dt = GraspLiftConfig(), 0.084
    terms = {"coverage": np.array([2.0, 2.0]), "height": np.array([0.1, 0.1]), "hold": np.array([1.0, 1.0])}
    expected = dt * (cfg.coverage_weight * 2.0 + cfg.height_weight * 0.1 + cfg.hold_weight * 1.0)
    out = rewards.total(terms, rewards.weights(cfg), dt, np.array([False, True]))
    np.testing.assert_allclose(out, [expected, 0.0], rtol=1e-15)
    assert expected == pytest.approx(0.084 * (0.1 + 1.0 + 2.0))


# ------------------------------------------------------------------ terminations
def test_the_episode_terminates_once_the_object_is_below_the_fall_height():
    cfg = GraspLiftConfig()                      # fall_height -0.05 m: 5 cm below the table top
    edge = TABLE_Z + cfg.fall_height
    z = np.array([edge - 1e-6, edge + 1e-6, TABLE_Z + 0.03, -1.0])
    f = frame(np.stack([np.full(4, 0.5), np.zeros(4), z], axis=1))
    np.testing.assert_array_equal(terminations.fell_term(f, cfg), [True, False, False, True])
    faulted = replace(f, faults=np.array([False, False, True, False]))
    flags = TASK.termination_terms(faulted, cfg)
    np.testing.assert_array_equal(terminations.any_of(flags), [True, False, True, True])


def test_truncation_is_time_up_without_termination():
    np.testing.assert_array_equal(
        terminations.truncated(np.array([119, 120, 121, 120]), 120, np.array([False, False, False, True])),
        [False, True, True, False])


# ------------------------------------------------------------------ observations
def test_teacher_sees_the_object_in_the_palm_frame_and_the_critic_its_world_state():
    # Palm at (1, 0, 0.5) turned 90 degrees about world z: the world +y axis is the palm's +x axis.
    c = np.cos(np.pi / 4)
    f = frame([[1.0, 0.2, 0.5]], palm_pose=[[1.0, 0.0, 0.5, c, 0, 0, c]], flags=[[True, False]],
              contact_weights=(1.0, 1.0), hand_q=[[0.3, -0.1]])
    f = replace(f, object_vel=np.array([[0.1, 0, 0, 0, 0, 0.2]]))
    t = observations.teacher(f, GraspLiftConfig())
    np.testing.assert_allclose(t, [[1.0, 0.0, 0.2, 0.0, 0.0, 0.3, -0.1]], atol=1e-12)
    critic = observations.critic(f, GraspLiftConfig())
    np.testing.assert_allclose(critic, np.concatenate([t, [[1.0, 0.2, 0.5, 0.1, 0, 0, 0, 0, 0.2]]], axis=1), atol=1e-12)


@pytest.mark.parametrize("mode, width, error_scale", [("q", 1, None), ("q_cmd", 2, "0.2"), ("q_tgt", 2, "half")])
def test_student_scale_of_each_observation_mode(mode, width, error_scale):
    mid, half, H = np.array([0.5, 1.0]), np.array([0.5, 0.25]), 3
    offset, scale = observations.student_scale(mode, mid, half, H)
    assert offset.shape == scale.shape == (width * H * 2,)
    np.testing.assert_array_equal(offset[:6], [0.5, 1.0] * 3)
    np.testing.assert_array_equal(scale[:6], [0.5, 0.25] * 3)
    if error_scale is not None:
        np.testing.assert_array_equal(offset[6:], np.zeros(6))
        np.testing.assert_array_equal(scale[6:], np.full(6, 0.2) if error_scale == "0.2" else [0.5, 0.25] * 3)


def test_the_env_composes_the_terms_of_the_task_it_is_given(monkeypatch):
    """A task with one reward term: the env's reward is dt times that term and its reward_terms hold only it."""
    import torch

    from bgr.envs.grasp_lift import GraspLiftEnv

    monkeypatch.setattr(registry, "_TASKS", dict(registry._TASKS))
    lift_only = register_task(replace(TASK, name="lift_only", summary="height reward only",
                                      rewards={"height": rewards.height_term}, reward_weights=lambda cfg: {"height": 2.0}))
    env = GraspLiftEnv("mujoco", "default", num_envs=2, seed=0, num_threads=1, task="lift_only")
    try:
        assert env.task is lift_only
        assert set(env.observation_spec["reward_terms"].keys()) == {"height"}
        env.set_seed(0)
        td = env.reset()
        for _ in range(3):
            td["action"] = env.action_spec.rand()
            td = env.step(td)["next"]
            assert set(td["reward_terms"].keys()) == {"height"}
            assert torch.allclose(td["reward"], env.policy_dt * 2.0 * td["reward_terms", "height"], rtol=1e-6, atol=0)
    finally:
        env.close()
    with pytest.raises(UnknownTaskError, match="unknown task 'nope'"):
        GraspLiftEnv("mujoco", "default", num_envs=1, task="nope")


# ------------------------------------------------------------------ randomisation and perturbed sensing
def test_servo_gains_scale_the_hand_only_and_keep_its_damping_ratio():
    from bgr.tasks.grasp_lift.randomization import servo_gains

    kp0, kd0, hand = np.array([100.0, 100.0, 4.0, 9.0]), np.array([10.0, 10.0, 0.2, 0.3]), slice(2, 4)
    kp, kd = servo_gains(kp0, kd0, hand, np.array([1.0, 4.0]), kp_factor=0.5, kd_factor=2.0)
    np.testing.assert_array_equal(kp[:, :2], [[100, 100], [100, 100]])
    np.testing.assert_array_equal(kd[:, :2], [[10, 10], [10, 10]])
    np.testing.assert_allclose(kp[:, 2:], [[2.0, 4.5], [8.0, 18.0]])
    np.testing.assert_allclose(kd[:, 2:], [[0.4, 0.6], [0.8, 1.2]])
    # Without the perturbation, kd / sqrt(kp) (the damping ratio times a constant) is the nominal one.
    kp, kd = servo_gains(kp0, kd0, hand, np.array([0.8, 1.2]))
    np.testing.assert_allclose(kd[:, 2:] / np.sqrt(kp[:, 2:]), np.tile(kd0[2:] / np.sqrt(kp0[2:]), (2, 1)))


def test_the_latency_fifo_applies_each_action_k_steps_late():
    from bgr.tasks.perturbations import delay_actions

    pending, valid = np.zeros((1, 2, 1)), np.zeros((1, 2), bool)
    applied = []
    for t in range(5):
        a, given, pending, valid = delay_actions(pending, valid, np.array([[float(t + 1)]]))
        applied.append((float(a[0, 0]), bool(given[0])))
    assert applied == [(0.0, False), (0.0, False), (1.0, True), (2.0, True), (3.0, True)]
    a, given, p2, v2 = delay_actions(np.zeros((2, 0, 1)), np.zeros((2, 0), bool), np.array([[5.0], [6.0]]))
    assert a.tolist() == [[5.0], [6.0]] and given.all() and p2.shape == (2, 0, 1)


def test_encoder_error_is_the_offset_plus_noise_of_the_given_std():
    from bgr.tasks.perturbations import Perturbation, draw_encoder_error

    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(draw_encoder_error(Perturbation(encoder_offset=0.02), 3, 2, rng), np.full((3, 2), 0.02))
    err = draw_encoder_error(Perturbation(encoder_noise_std=0.01, encoder_offset=-0.5), 20000, 1, rng)
    assert abs(err.mean() + 0.5) < 4 * 0.01 / np.sqrt(20000) and abs(err.std() - 0.01) < 3e-4


def test_object_physics_is_declared_value_times_draw_times_perturbation():
    from types import SimpleNamespace

    from bgr.tasks.grasp_lift.randomization import object_physics

    objs = [SimpleNamespace(mass=0.2, friction=0.8), SimpleNamespace(mass=1.0, friction=0.5)]
    draw = SimpleNamespace(mass_factor=np.array([1.5, 0.5]), friction=np.array([1.0, 1.2]))
    mass, friction = object_physics(objs, draw, mass_factor=2.0, friction_factor=0.5)
    np.testing.assert_allclose(mass, [0.6, 1.0])
    np.testing.assert_allclose(friction, [0.4, 0.3])
