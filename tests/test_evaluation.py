"""The success rule of the evaluation protocol on synthetic object trajectories."""

import numpy as np

from bgr.tasks.grasp_lift.evaluation import EpisodeOutcome, EpisodeTracker, EvalProtocol, summarize

DT = 0.084
GOAL = np.array([[0.5, 0.0, 0.2]])
Z_REST = np.array([0.03])


def run(positions, lifting=None, fault_at=None):
    tracker = EpisodeTracker(1, EvalProtocol(), DT)
    for k, p in enumerate(positions):
        lift = np.array([True]) if lifting is None else np.array([lifting[k]])
        tracker.update((k + 1) * DT, np.array([p]), GOAL, Z_REST, lift, np.array([fault_at == k]))
    return tracker.outcomes(["obj"])[0]


def test_hold_of_two_seconds_succeeds_and_reports_when_it_began():
    start = 10
    path = [[0.5, 0.0, 0.03]] * start + [[0.5, 0.0, 0.17]] * 40
    out = run(path)
    assert out.success
    # The object entered the region during step `start` (time start*DT .. (start+1)*DT).
    assert np.isclose(out.time_to_hold_s, start * DT)


def test_hold_shorter_than_two_seconds_fails():
    n_in = int(2.0 / DT) - 1            # 23 steps x 84 ms = 1.93 s
    path = [[0.5, 0.0, 0.03]] * 5 + [[0.5, 0.0, 0.2]] * n_in + [[0.5, 0.0, 0.03]] * 30
    assert not run(path).success


def test_interrupted_hold_restarts_the_clock():
    half = int(1.5 / DT)
    path = [[0.5, 0.0, 0.2]] * half + [[0.9, 0.0, 0.2]] + [[0.5, 0.0, 0.2]] * half
    assert not run(path).success
    assert run(path + [[0.5, 0.0, 0.2]] * 10).success


def test_outside_radius_or_on_the_table_never_succeeds():
    assert not run([[0.5, 0.0, 0.2 - 0.101]] * 60).success          # 10.1 cm below the goal
    low_goal_path = [[0.5, 0.0, Z_REST[0] + 0.01]] * 60             # within 10 cm of nothing lifted
    assert not run(low_goal_path).success


def test_attempts_count_reach_to_lift_transitions():
    lifting = [False] * 5 + [True] * 5 + [False] * 5 + [True] * 40
    path = [[0.5, 0.0, 0.03]] * 15 + [[0.5, 0.0, 0.2]] * 40
    out = run(path, lifting)
    assert out.attempts == 2 and out.successful_attempts == 1 and out.success


def test_fault_excludes_the_episode_from_success_figures():
    path = [[0.5, 0.0, 0.2]] * 60
    out = run(path, fault_at=3)
    assert out.physics_fault and not out.success
    summary = summarize([out, EpisodeOutcome("b", True, 1.0, 1, 1, False), EpisodeOutcome("c", False, np.nan, 2, 0, False)])
    assert summary["physics_faults"] == 1
    assert summary["objects_grasped"] == 0.5
    assert np.isclose(summary["per_attempt_success"], 1 / 3)
    assert summary["time_to_hold_s"] == 1.0


def test_an_object_that_fell_off_ends_the_episode_as_a_failure_and_later_faults_do_not_count():
    tracker = EpisodeTracker(1, EvalProtocol(), DT)
    up = np.array([[0.5, 0.0, 0.2]])
    no, yes = np.array([False]), np.array([True])
    tracker.update(DT, np.array([[0.5, 0.0, -0.3]]), GOAL, Z_REST, no, no, ended=yes)
    for k in range(2, 40):
        tracker.update(k * DT, up, GOAL, Z_REST, yes, yes if k == 30 else no, ended=no)
    out = tracker.outcomes(["obj"])[0]
    assert not out.success and not out.physics_fault


def test_fault_reasons_are_counted_and_shown_apart_from_success():
    from bgr.report import report_markdown
    from bgr.tasks.grasp_lift.evaluation import format_table

    faulted = [EpisodeOutcome("a", False, np.nan, 1, 0, True, fault_reason="MuJoCo warning BADQACC"),
               EpisodeOutcome("b", False, np.nan, 0, 0, True, fault_reason="MuJoCo warning BADQACC"),
               EpisodeOutcome("c", False, np.nan, 0, 0, True, fault_reason="joint faster than 1000.0 rad/s")]
    summary = summarize(faulted + [EpisodeOutcome("d", True, 1.0, 1, 1, False)])
    assert summary["fault_reasons"] == {"MuJoCo warning BADQACC": 2, "joint faster than 1000.0 rad/s": 1}
    assert summary["objects_grasped"] == 1.0 and summary["valid_episodes"] == 1     # faults never averaged in
    line = [r for r in format_table(summary, "t").splitlines() if "physics fault" in r][0]
    assert line.endswith("3  (MuJoCo warning BADQACC: 2, joint faster than 1000.0 rad/s: 1)")
    summary.update(policy="p", backend="mujoco", robot="r", seed=0, wall_time_s=1.0)
    assert "| physics faults | 3  (MuJoCo warning BADQACC: 2" in report_markdown(summary, [])


def staged(engage, touching, lifting, heights):
    """Outcome of a synthetic episode given per-step engage, contact, lift phase and object height."""
    tracker = EpisodeTracker(1, EvalProtocol(), DT)
    for k, (e, c, lift, z) in enumerate(zip(engage, touching, lifting, heights)):
        tracker.update((k + 1) * DT, np.array([[0.5, 0.0, z]]), GOAL, Z_REST, np.array([lift]), np.array([False]),
                       engage=np.array([e]), touching=np.array([c]))
    return tracker.outcomes(["obj"])[0]


def test_failure_mode_names_the_last_stage_a_failed_episode_reached():
    from bgr.tasks.grasp_lift.evaluation import failure_mode
    n, z0 = 40, Z_REST[0]
    off, on = [False] * n, [True] * n
    assert failure_mode(staged(off, off, off, [z0] * n)) == "never_engaged"
    assert failure_mode(staged(on, off, off, [z0] * n)) == "no_contact"
    assert failure_mode(staged(on, on, off, [z0] * n)) == "no_lift"
    # A lift that raises the object 2 cm (below the protocol's 3 cm) slipped; one that reached 8 cm dropped it.
    assert failure_mode(staged(on, on, on, [z0 + 0.02] * n)) == "slipped_at_lift"
    dropped = staged(on, on, on, [z0 + 0.08] * 5 + [z0] * (n - 5))
    assert failure_mode(dropped) == "dropped" and np.isclose(dropped.max_lift_m, 0.08)
    held = staged(on, on, on, [0.2] * n)
    assert held.success and failure_mode(held) == ""
    # Without the engage / contact signals the stage before a lift is unknown, never guessed.
    assert failure_mode(run([[0.5, 0.0, z0]] * n, lifting=off)) == "unknown"


def test_failure_modes_are_counted_per_object_and_in_total():
    z0 = Z_REST[0]
    a = staged([False] * 10, [False] * 10, [False] * 10, [z0] * 10)
    b = staged([True] * 10, [True] * 10, [True] * 10, [z0 + 0.01] * 10)
    s = summarize([a, b, EpisodeOutcome("obj", True, 1.0, 1, 1, False)])
    assert s["failure_modes"] == {"never_engaged": 1, "slipped_at_lift": 1}
    assert s["per_object"]["obj"] == {"episodes": 3, "grasped": 1,
                                      "failures": {"never_engaged": 1, "slipped_at_lift": 1}}


def test_report_lists_failed_objects_with_their_size_and_where_they_stopped():
    from bgr.report import failure_lines
    s = {"failure_modes": {"slipped_at_lift": 3, "no_lift": 1},
         "per_object": {"box": {"episodes": 4, "grasped": 0, "size_cm": [21.0, 15.8, 6.0], "mass_kg": 0.411,
                                "failures": {"slipped_at_lift": 3, "no_lift": 1}},
                        "ball": {"episodes": 4, "grasped": 4}}}
    text = "\n".join(failure_lines(s))
    assert "| box | 21 x 15.8 x 6 | 0.411 | 4 / 4 | slipped_at_lift 3, no_lift 1 |" in text
    assert "ball" not in text
    assert failure_lines({"failure_modes": {}, "per_object": {}}) == []
