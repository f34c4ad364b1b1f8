"""Evaluation protocols: re-grasp counting, the dynamic move, the workspace grid, reports, and tiny end-to-end runs."""

import hashlib
import json
import re
import struct

import numpy as np
import pytest

from bgr.objects.spec import ObjectSpec
from bgr.tasks.grasp_lift.evaluation import EpisodeTracker, EvalProtocol, summarize
from bgr.tasks.grasp_lift import GraspLiftConfig, draw_episodes
from bgr.tasks.grasp_lift.protocols import (WorkspaceGrid, cell_objects, chunks, draw_move, episode_rng, near_spherical, roundness,
                                 static_plan, workspace_figures, workspace_plan)

DT = 0.084
GOAL = np.array([[0.5, 0.0, 0.2]])
Z_REST = np.array([0.03])
BOX_X, BOX_Y = (0.45, 0.60), (-0.12, 0.12)


def _run(tracker, world_positions, world_lifting, t0=0.0):
    for k in range(len(world_positions[0])):
        pos = np.array([p[k] for p in world_positions])
        lift = np.array([lf[k] for lf in world_lifting])
        n = len(pos)
        tracker.update(t0 + (k + 1) * DT, pos, np.repeat(GOAL, n, 0), np.repeat(Z_REST, n), lift, np.zeros(n, bool))


def test_regrasps_and_per_attempt_success_of_a_constructed_lifting_sequence():
    down, up = [0.5, 0.0, 0.03], [0.5, 0.0, 0.2]
    # World 0: three lifts; the first two drop the object, the third holds it 3 s -> 2 re-grasps, 1 success.
    lift0 = [False] * 3 + [True] * 4 + [False] * 3 + [True] * 4 + [False] * 3 + [True] * 40
    pos0 = [down] * 17 + [up] * 40
    # World 1: one lift that never raises the object -> 0 re-grasps, a failure.
    lift1 = [False] * 5 + [True] * 52
    pos1 = [down] * 57
    tr = EpisodeTracker(2, EvalProtocol(), DT)
    _run(tr, [pos0, pos1], [lift0, lift1])
    a, b = tr.outcome(0, "a"), tr.outcome(1, "b")
    assert (a.attempts, a.regrasps, a.successful_attempts, a.success) == (3, 2, 1, True)
    assert (b.attempts, b.regrasps, b.successful_attempts, b.success) == (1, 0, 0, False)
    s = summarize([a, b])
    assert s["per_attempt_success"] == pytest.approx(1 / 4)      # one successful attempt of four
    assert s["regrasps_mean"] == pytest.approx(1.0)              # (2 + 0) / 2
    assert s["episodes_with_regrasp"] == 1 and s["successes_after_regrasp"] == 1
    assert a.time_to_hold_s == pytest.approx(17 * DT)            # entered it during step 18 (17 DT .. 18 DT)


def test_tracker_reset_starts_a_world_afresh_with_its_own_clock():
    tr = EpisodeTracker(2, EvalProtocol(), DT)
    up = [[0.5, 0.0, 0.2]] * 30
    _run(tr, [up, up], [[True] * 30, [True] * 30])
    assert tr.succeeded.all()
    tr.reset([0])
    assert not tr.succeeded[0] and tr.succeeded[1] and tr.attempts[0] == 0
    # World 0's new episode: 1 s on the table, then lifted; its clock restarts at 0 (per-world times).
    for k in range(60):
        p = np.array([[0.5, 0.0, 0.03 if k < 12 else 0.2], [0.5, 0.0, 0.03]])
        tr.update(np.array([(k + 1) * DT, 99.0]), p, np.repeat(GOAL, 2, 0), np.repeat(Z_REST, 2),
                  np.array([k >= 10, False]), np.zeros(2, bool))
    assert tr.succeeded[0] and tr.success_time[0] == pytest.approx(12 * DT)
    assert tr.attempts[0] == 1


def test_roundness_matches_closed_forms_and_picks_the_spheres_first():
    sphere = ObjectSpec("s", "sphere", (0.03,))
    cube = ObjectSpec("c", "box", (0.02, 0.02, 0.02))
    ell = ObjectSpec("e", "ellipsoid", (0.03, 0.02, 0.02))
    cyl = ObjectSpec("y", "cylinder", (0.04, 0.02))          # 8 x 8 x 4 cm, fills pi/4 of its box
    assert roundness(sphere) == pytest.approx(1.0)
    assert roundness(cube) == pytest.approx(np.pi / 6)       # extents ratio 1, fills all of its box
    assert roundness(ell) == pytest.approx(2 / 3)            # ratio 2/3, fills pi/6 like a sphere
    assert roundness(cyl) == pytest.approx(0.5 * (np.pi / 6) / (np.pi / 4))
    picked = near_spherical((cyl, cube, ell, sphere), 3)
    assert [o.name for o in picked] == ["s", "e", "c"]
    big, tiny = ObjectSpec("big", "sphere", (0.07,)), ObjectSpec("tiny", "sphere", (0.01,))   # 14 cm, 2 cm
    assert [o.name for o in near_spherical((big, cyl, tiny, ell), 2)] == ["e", "y"]           # outside 3-12 cm
    with pytest.raises(ValueError, match="needs 5 objects"):
        near_spherical((cyl, cube, ell, sphere), 5)


def test_dynamic_move_draws_stay_in_the_box_and_far_enough():
    rng = episode_rng(0, 3, 1)
    start = np.array([0.5, 0.0])
    pts = np.array([draw_move(rng, start, BOX_X, BOX_Y, 0.05) for _ in range(500)])
    assert np.all(np.linalg.norm(pts - start, axis=1) >= 0.05)
    assert np.all((pts[:, 0] >= BOX_X[0]) & (pts[:, 0] <= BOX_X[1]) & (pts[:, 1] >= BOX_Y[0]) & (pts[:, 1] <= BOX_Y[1]))
    # Same key, same destination; another key, another one.
    assert np.array_equal(draw_move(episode_rng(0, 3, 1), start, BOX_X, BOX_Y, 0.05),
                          draw_move(episode_rng(0, 3, 1), start, BOX_X, BOX_Y, 0.05))
    with pytest.raises(ValueError, match="no spot"):
        draw_move(rng, start, BOX_X, BOX_Y, 0.5)           # the box diagonal is 0.28 m


def test_workspace_grid_cells_inside_and_outside_the_box_by_hand():
    g = WorkspaceGrid(4, 3, (0.30, 0.90), (-0.30, 0.30))
    x, y = g.axes()
    assert np.allclose(x, [0.375, 0.525, 0.675, 0.825]) and np.allclose(y, [-0.2, 0.0, 0.2])
    c = g.centres()
    assert c.shape == (12, 2) and np.allclose(c[5], [0.525, 0.0]) and np.allclose(c[4], [0.375, 0.0])
    inside = g.inside(BOX_X, BOX_Y)
    assert inside.tolist() == [i == 5 for i in range(12)]          # only x 0.525, y 0 lies in the box
    plan = workspace_plan(g, 2, 25)
    assert len(plan) == 24 and plan.cell.tolist() == [i for i in range(12) for _ in range(2)]
    assert plan.draw_key.tolist() == [0, 1] * 12                    # every cell sees the same draws
    assert plan.object_index.tolist() == [0, 12] * 12               # 2 of 25 objects, spread: floor(j * 25 / 2)
    assert cell_objects(10, 78).tolist() == [0, 7, 15, 23, 31, 39, 46, 54, 62, 70]
    assert cell_objects(4, 3).tolist() == [0, 1, 2, 0]              # more episodes than objects: j mod K
    # The per-cell config pins the spawn to the cell centre.
    from dataclasses import replace

    cfg = replace(GraspLiftConfig(), spawn_x=tuple(plan.spawn_x[11]), spawn_y=tuple(plan.spawn_y[11]))
    d = draw_episodes(episode_rng(0, 1), 1, 25, cfg, np.array([1]))
    assert np.allclose(d.object_xy[0], c[5])

    class O:
        def __init__(self, cell, success):
            self.cell, self.success, self.physics_fault, self.episode = cell, success, False, 0

    outs = [O(5, True), O(5, True), O(0, True), O(0, False), O(11, False)]
    f = workspace_figures(outs, g, BOX_X, BOX_Y)
    assert f["success_inside_box"] == 1.0
    assert f["success_outside_box"] == pytest.approx((0.5 + 0.0) / 2)   # cells 0 and 11; empty cells skipped
    assert f["cell_success"][0] == 0.5 and f["cell_success"][1] is None and f["cell_episodes"][5] == 2


def test_chunks_hold_at_most_max_objects_distinct_objects():
    plan = static_plan(25, 10, BOX_X, BOX_Y)
    parts = chunks(plan, 4)
    assert [len(p) for p in parts] == [4, 4, 4, 4, 4, 4, 1]
    assert all(len(set(plan.object_index[p].tolist())) <= 4 for p in parts)
    assert np.array_equal(np.concatenate(parts), np.arange(25))
    assert len(chunks(plan, 10)) == 1                                  # all ten objects fit in one scene
    assert [len(p) for p in chunks(plan, 9)] == [9, 9, 7]                # objects 0-8 | 9, 0-7 | 8, 9, 0-4


def _png_size(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def test_heat_map_is_a_png_of_the_figure_size(tmp_path):
    from bgr.report import DPI, FIGSIZE, workspace_heatmap

    g = WorkspaceGrid(5, 4)

    class O:
        def __init__(self, cell, success):
            self.cell, self.success, self.physics_fault, self.episode = cell, success, False, 0

    figs = workspace_figures([O(i, i % 3 == 0) for i in range(20)], g, BOX_X, BOX_Y)
    path = workspace_heatmap(tmp_path / "ws.png", figs, "test")
    assert _png_size(path) == (int(FIGSIZE[0] * DPI), int(FIGSIZE[1] * DPI))


def test_dynamic_move_really_moves_the_object_and_the_reach_target_follows():
    from bgr.envs.grasp_lift import GraspLiftEnv
    from bgr.evaluate import SCRIPTED_LIFT_DELAY_S, evaluation_config, scripted_policy
    from bgr.objects.library import default_objects

    cfg = evaluation_config(EvalProtocol(window_s=3.0))
    env = GraspLiftEnv("mujoco", "default", default_objects()[9:11], num_envs=2, config=cfg, arm="timer",
                       lift_delay=SCRIPTED_LIFT_DELAY_S, synergy=None, num_threads=1, seed=1)
    try:
        pol = scripted_policy(env)
        td = env.reset()
        for _ in range(6):                                   # 0.5 s: the arm is on its way, nothing engaged
            td = env.step(pol(td))["next"]
        assert not env.arm.engaged.any()
        before = env.backend.object_state()[0][:, :3].copy()
        goal0, est0 = env.episode.goal.copy(), env.episode.object_estimate.copy()
        xy = np.array([draw_move(episode_rng(0, i, 1), before[i, :2], cfg.spawn_x, cfg.spawn_y, 0.05) for i in range(2)])
        env.move_objects(np.arange(2), xy)
        td = env.step(pol(td))["next"]
        after = env.backend.object_state()[0][:, :3]
        assert np.allclose(after[:, :2], xy, atol=2e-3)                      # read back from the engine
        assert np.all(np.linalg.norm(after[:, :2] - before[:, :2], axis=1) >= 0.05 - 2e-3)
        assert np.allclose(after[:, 2], before[:, 2], atol=2e-3)             # still resting on the table
        assert np.all((xy[:, 0] >= cfg.spawn_x[0]) & (xy[:, 0] <= cfg.spawn_x[1]))
        assert np.all((xy[:, 1] >= cfg.spawn_y[0]) & (xy[:, 1] <= cfg.spawn_y[1]))
        assert np.allclose(env.episode.goal[:, :2] - goal0[:, :2], xy - before[:, :2])
        assert np.allclose(env.episode.object_estimate[:, :2], est0[:, :2] + xy - before[:, :2])
        assert np.allclose(td["goal_position"].numpy()[:, :2], env.episode.goal[:, :2], atol=1e-6)
        for _ in range(20):
            td = env.step(pol(td))["next"]
        # The arm engaged at the new spot: its frozen reach target is the moved estimate plus its offset.
        assert env.arm.engaged.all()
        expect = env.episode.object_estimate[:, :2] + env.arm.reach_offset[:, :2]
        assert np.allclose(env.arm.frozen_target[:, :2], expect, atol=1e-9)
    finally:
        env.close()


@pytest.mark.slow
def test_scripted_and_timer_arm_runs_end_to_end_with_reports(tmp_path):
    from bgr.evaluate import evaluate
    from bgr.learn.policies import shipped_policy_path
    from bgr.report import write_report
    from bgr.robot.loader import load_robot

    proto = EvalProtocol(window_s=9.0)
    spec = load_robot("default")
    scripted = evaluate("mujoco", spec, "scripted", episodes=3, num_envs=2, threads=1, protocol=proto)
    again = evaluate("mujoco", spec, "scripted", episodes=3, num_envs=3, threads=1, protocol=proto)
    # Per-episode seeds: the same episodes whatever the number of worlds (2 worlds refill one of them).
    assert [o["time_to_hold_s"] for o in scripted["outcomes"]] == [o["time_to_hold_s"] for o in again["outcomes"]]
    assert [o["object_name"] for o in scripted["outcomes"]] == ["cube_5", "box_4x6x8", "box_flat_10x6x3"]
    timer = evaluate("mujoco", spec, "student", episodes=2, num_envs=2, threads=1, protocol=proto, arm="timer")
    assert timer["arm"] == "timer" and scripted["arm"] == "own" and timer["task"] == "static"
    # The lift delays show in the hold times: no hold can start before the arm lifts (engage >= 0.7 s + delay).
    for s, delay in ((scripted, 1.5), (timer, 5.0)):
        for o in s["outcomes"]:
            assert o["attempts"] <= 1                               # a timer lift is never undone
            if o["success"]:
                assert o["time_to_hold_s"] >= delay
    assert scripted["objects_grasped"] > 0                           # the scripted closure holds the cube here
    path = shipped_policy_path("student", spec)
    assert timer["checkpoint_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert timer["checkpoint"] == "bgr/policies/bgr-default/student.pt"     # cited from the package root
    written = write_report(tmp_path, timer)
    assert {p.name for p in written} == {"results.json", "report.md", "per_object.png"}
    res = json.loads((tmp_path / "results.json").read_text())
    for key in ("episodes", "objects_grasped", "per_attempt_success", "time_to_hold_s", "physics_faults", "backend",
                "policy", "robot", "seed", "objects", "arm", "perturbation", "task", "bgr_version",
                "checkpoint_sha256", "regrasps_mean", "outcomes", "seeding", "protocol"):
        assert key in res, key
    import bgr

    assert res["bgr_version"] == bgr.__version__ and res["perturbation"]["name"] == "nominal"
    md = (tmp_path / "report.md").read_text()
    assert timer["checkpoint_sha256"] in md and "mujoco" in md
    assert _png_size(tmp_path / "per_object.png") == (640, 480)


def test_dynamic_evaluation_moves_every_episode_before_it_engages():
    from bgr.evaluate import evaluate

    s = evaluate("mujoco", "default", "scripted", episodes=2, num_envs=2, threads=1, task="dynamic",
                 protocol=EvalProtocol(window_s=1.0))
    d = s["dynamic"]
    assert d["not_moved"] == 0 and d["engaged_before_move"] == 0
    assert d["objects"][:4] == ["sphere_r20", "sphere_r30", "sphere_r40", "sphere_r50"]
    for o in s["outcomes"]:
        step = np.linalg.norm(np.subtract(o["moved_to"], o["spawn_xy"]))
        assert step >= 0.05 and BOX_X[0] <= o["moved_to"][0] <= BOX_X[1] and BOX_Y[0] <= o["moved_to"][1] <= BOX_Y[1]


@pytest.mark.slow
def test_chunked_object_sets_give_the_same_episodes_as_one_scene():
    from bgr.evaluate import evaluate

    objs = tuple(ObjectSpec(f"box_{i}", "box", (0.02 + 0.004 * i, 0.025, 0.02)) for i in range(5))
    kw = dict(episodes=6, num_envs=2, threads=1, protocol=EvalProtocol(window_s=2.5))
    one = evaluate("mujoco", "default", "scripted", objects=objs, **kw)
    split = evaluate("mujoco", "default", "scripted", objects=objs, max_objects=2, **kw)   # 3 envs of <= 2 objects
    assert [o["object_name"] for o in one["outcomes"]] == [f"box_{i % 5}" for i in range(6)]
    for a, b in zip(one["outcomes"], split["outcomes"]):
        assert a["object_name"] == b["object_name"] and a["steps"] == b["steps"]
        assert a["success"] == b["success"] and a["attempts"] == b["attempts"]
    assert one["objects"] == "custom (5 objects)"


@pytest.mark.slow
def test_eval_cli_workspace_writes_results_and_heat_map(tmp_path):
    from bgr.cli import main

    out = tmp_path / "ws"
    assert main(["eval", "--policy", "scripted", "--task", "workspace", "--grid", "2,1", "--extent",
                 "0.40,0.70,-0.05,0.05", "--episodes", "1", "--window", "1", "--threads", "1", "--out", str(out)]) == 0
    res = json.loads((out / "results.json").read_text())
    w = res["workspace"]
    assert w["grid"] == {"nx": 2, "ny": 1, "x_range": [0.4, 0.7], "y_range": [-0.05, 0.05]}
    assert np.allclose(w["cell_centres"], [[0.475, 0.0], [0.625, 0.0]])
    assert w["cell_inside_box"] == [True, False] and w["cell_episodes"] == [1, 1]
    assert res["command"].startswith("bgr eval --backend mujoco") and "--task workspace --grid 2,1" in res["command"]
    assert _png_size(out / "workspace.png") == (640, 480)


def test_eval_cli_refuses_options_the_mode_would_ignore(capsys):
    from bgr.cli import main

    assert main(["eval", "--grid", "3,3"]) == 2
    assert re.search("--grid does not apply with --task static", capsys.readouterr().err)
    assert main(["eval", "--task", "workspace", "--move-at", "1.0"]) == 2
    assert re.search("--move-at does not apply with --task workspace", capsys.readouterr().err)
    assert main(["eval", "--table2", "--task", "dynamic", "--arm", "timer"]) == 2
    assert re.search("--task, --arm do not apply with --table2", capsys.readouterr().err)


def test_table2_layout_from_run_summaries():
    from bgr.experiments.table2 import row_figures, table2_markdown, table2_rows

    def run(grasped, per_attempt, tth, extra=None):
        return {"objects_grasped": grasped, "per_attempt_success": per_attempt, "time_to_hold_s": tth,
                "regrasps_mean": 0.5, "successes_after_regrasp": 3, "valid_episodes": 200, **(extra or {})}

    runs = {"static:ycb-proxy": run(0.96, 0.85, 3.1), "static:random": run(0.95, 0.8, None),
            "dynamic": run(0.92, 0.9, 2.0), "workspace": run(0.8, 0.8, 2.0, {"workspace": {
                "success_outside_box": 0.9, "success_inside_box": 0.97}})}
    f = row_figures(runs, ["ycb-proxy", "random"])
    assert f["objects_grasped"] == {"ycb-proxy": 0.96, "random": 0.95}
    assert f["dynamic_success"] == 0.92 and f["workspace_outside_box"] == 0.9
    rows = table2_rows("student", with_teacher=True)
    assert [(r.policy, r.arm) for r in rows] == [("scripted", None), ("student", "timer"), ("student", None),
                                                ("teacher", None)]
    table = {"title": "T", "object_sets": ["ycb-proxy", "random"], "episodes": {"static": 200}, "bgr_version": "x",
             "backend": "mujoco", "seed": 0,
             "rows": [{"label": "ours", "figures": f, "runs": {}, "folders": {}}]}
    md = table2_markdown(table).splitlines()
    head = [c.strip() for c in md[2].strip("|").split("|")]
    cells = [c.strip() for c in md[4].strip("|").split("|")]
    assert head[:3] == ["method", "objects grasped (ycb-proxy)", "objects grasped (random)"]
    row = dict(zip(head, cells))
    assert row["objects grasped (ycb-proxy)"] == "96.0 %" and row["time to hold (random)"] == "n/a"
    assert row["dynamic success"] == "92.0 %" and row["workspace (outside box)"] == "90.0 %"
