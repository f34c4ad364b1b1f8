"""QP arm controller (bgr.control.qp_arm) and its collision geometry: joint limits over random steps,
obstacle distances checked by brute force, infeasibility reported with zero velocity, the DLS path untouched."""

from __future__ import annotations

import numpy as np
import pytest

from bgr.arm.interface import ArmCommand
from bgr.control.collision import Box, Capsule, Plane, Sphere, arm_capsules, capsule_segments
from bgr.control.ik import arm_command_sequence, dls_ik
from bgr.control.lowlevel import LowLevelConfig, LowLevelController, palm_jacobian_and_twist
from bgr.control.qp_arm import QPArmConfig, QPArmController, QPStatus
from bgr.control.twist import bounded_twist, pose_error
from bgr.geometry import mat_to_pose
from bgr.kinematics import palm_chain
from bgr.robot.loader import load_robot
from bgr.robot.urdf import robot_model

H = 0.084                      # s: one policy step (21 x 4 ms), how long each qd is held
TOL_Q = 1e-6                   # rad: joint limits hold to this over a step
rng = np.random.default_rng(7)
SPEC = load_robot("default")
CHAIN = palm_chain(SPEC)
LOWER, UPPER, QD_MAX = SPEC.arm.lower, SPEC.arm.upper, 1.5


def sampled_distance(p0: np.ndarray, p1: np.ndarray, radius: np.ndarray, box_center, box_half, k: int = 401):
    """Capsule-to-axis-aligned-box distance by the closed-form point-box distance at k points per segment.

    The distance is 1-Lipschitz along the segment, so the true value is at most half a spacing lower.
    """
    t = np.linspace(0.0, 1.0, k)
    pts = p0[..., None, :] + t[:, None] * (p1 - p0)[..., None, :]
    outside = np.maximum(np.abs(pts - np.asarray(box_center)) - np.asarray(box_half), 0.0)
    d = np.linalg.norm(outside, axis=-1).min(axis=-1) - radius
    spacing = np.linalg.norm(p1 - p0, axis=-1) / (k - 1)
    return d, spacing / 2


def test_primitive_distances_match_brute_force():
    """Each distance against the minimum over sampled points, which exceeds it by at most half a spacing
    per sampled segment (distances are 1-Lipschitz along a segment)."""
    N, C, k = 4, 6, 301
    p0, p1 = rng.uniform(-0.3, 0.3, (2, N, C, 3))
    r = rng.uniform(0.01, 0.05, C)
    t = np.linspace(0, 1, k)
    seg = p0[..., None, :] + t[:, None] * (p1 - p0)[..., None, :]          # (N, C, k, 3)
    half_step = np.linalg.norm(p1 - p0, axis=-1) / (2 * (k - 1))
    a, b = rng.uniform(-0.3, 0.3, (2, 3))
    obs = a + t[:, None] * (b - a)
    half = np.array([0.05, 0.1, 0.02])
    excess = np.abs(seg - a) - half
    box_sdf = np.linalg.norm(np.maximum(excess, 0.0), axis=-1) + np.minimum(excess.max(-1), 0.0)
    cases = [
        ("sphere", Sphere(a, 0.04), np.linalg.norm(seg - a, axis=-1).min(-1) - 0.04, half_step),
        ("plane", Plane(-0.1), seg[..., 2].min(-1) + 0.1, 0 * half_step),
        ("capsule", Capsule(a, b, 0.03), np.linalg.norm(seg[..., :, None, :] - obs, axis=-1).min((-2, -1)) - 0.03,
         half_step + np.linalg.norm(b - a) / (2 * (k - 1))),
        ("box", Box(a, half), box_sdf.min(-1), half_step),
    ]
    for name, obstacle, sampled, bound in cases:
        d, n, s = obstacle.distance(p0, p1, r)
        gap = sampled - r - d
        assert gap.min() >= -1e-6 and np.all(gap <= bound + 1e-6), name
        np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-9, err_msg=name)


def test_capsules_follow_the_urdf_collision_geometry():
    caps = arm_capsules(SPEC, CHAIN)
    assert {c.link for c in caps} == {f"link{i}" for i in range(1, 8)} | {"hx5_d20_right_base"}
    model = robot_model(SPEC)
    q = rng.uniform(LOWER, UPPER, (3, 7))
    p0, p1 = capsule_segments(caps, CHAIN.link_frames(q)[0])
    # link5: URDF capsule radius 0.05, length 0.19 at xyz (0, 0, 0.095) along the link's z axis.
    k = next(i for i, c in enumerate(caps) if c.link == "link5")
    for w in range(3):
        T = model.link_pose("link5", dict(zip(SPEC.arm.joints, q[w])))
        np.testing.assert_allclose((p0[w, k] + p1[w, k]) / 2, T[:3, :3] @ [0, 0, 0.095] + T[:3, 3], atol=1e-9)
        np.testing.assert_allclose(np.abs((p1[w, k] - p0[w, k]) @ T[:3, 2]), 0.19, atol=1e-9)
    assert caps[k].radius == 0.05
    # The palm box (0.0415 x 0.105 x 0.095 at (-0.00575, -0.0025, 0.0475)) lies inside its capsules.
    ids = [i for i, c in enumerate(caps) if c.link == "hx5_d20_right_base"]
    corners = np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T * [0.02075, 0.0525, 0.0475] + [-0.00575, -0.0025, 0.0475]
    T = model.link_pose("hx5_d20_right_base", dict(zip(SPEC.arm.joints, q[0])))
    world = corners @ T[:3, :3].T + T[:3, 3]
    d = [Sphere(c, 0.0).distance(p0[:1, ids], p1[:1, ids], np.array([caps[i].radius for i in ids]))[0].min()
         for c in world]
    assert max(d) <= 1e-9


def test_unconstrained_qp_is_the_dls_answer():
    qp = QPArmController(CHAIN, 5, LOWER, UPPER, QD_MAX, H, config=QPArmConfig(posture_weight=0.0))
    q = SPEC.arm_home + rng.uniform(-0.3, 0.3, (5, 7))
    _, J = CHAIN.fk_and_jacobian(q)
    twist = rng.uniform(-0.05, 0.05, (5, 6))
    qd, status = qp.solve(q, J, twist)
    assert np.all(status == QPStatus.OK)
    np.testing.assert_allclose(qd, dls_ik(J, twist, 0.05), atol=1e-6)


def test_joint_limits_hold_over_1000_random_steps_near_the_limits():
    N, margin = 10, QPArmConfig().limit_margin
    qp = QPArmController(CHAIN, N, LOWER, UPPER, QD_MAX, H, home=SPEC.arm_home)
    for _ in range(100):
        side = rng.integers(0, 2, (N, 7))
        q = np.where(side == 0, LOWER + rng.uniform(0, 0.15, (N, 7)), UPPER - rng.uniform(0, 0.15, (N, 7)))
        _, J = CHAIN.fk_and_jacobian(q)
        twist = np.concatenate([rng.uniform(-0.5, 0.5, (N, 3)), rng.uniform(-2.0, 2.0, (N, 3))], axis=1)
        qd, status = qp.solve(q, J, twist)
        assert np.all(status == QPStatus.OK)
        q_next = q + qd * H
        assert np.all(q_next >= LOWER - TOL_Q) and np.all(q_next <= UPPER + TOL_Q)
        # Inside the margin a joint may stay but never moves further toward its limit.
        assert np.all(q_next >= np.minimum(q, LOWER + margin) - TOL_Q)
        assert np.all(q_next <= np.maximum(q, UPPER - margin) + TOL_Q)
        assert np.all(np.abs(qd) <= QD_MAX + 1e-6)


def _drive(solve, q0: np.ndarray, target: np.ndarray, steps: int) -> np.ndarray:
    """Integrate the command (q += qd h, clipped to the limits) toward a palm target; returns q (steps + 1, 1, 7)."""
    cfg = LowLevelConfig()
    qs = [q0]
    for _ in range(steps):
        J, twist = palm_jacobian_and_twist(CHAIN, qs[-1], target, cfg)
        qs.append(np.clip(qs[-1] + solve(qs[-1], J, twist) * H, LOWER, UPPER))
    return np.array(qs)


def test_qp_arm_keeps_its_links_off_a_box_that_the_dls_arm_drives_into():
    # The palm goes straight down from home (0.5, 0, 0.3) to 0.12 m; a 10 x 10 x 4 cm box sits in the way.
    box_c, box_h = np.array([0.5, 0.0, 0.2]), np.array([0.05, 0.05, 0.02])
    caps = arm_capsules(SPEC, CHAIN)
    radius = np.array([c.radius for c in caps])
    home = SPEC.arm_home[None]
    target = mat_to_pose(CHAIN.fk(home)).copy()
    target[:, 2] = 0.12
    cfg = QPArmConfig()
    qp = QPArmController(CHAIN, 1, LOWER, UPPER, QD_MAX, H, home=SPEC.arm_home, capsules=caps,
                         obstacles=[Box(box_c, box_h), Plane(0.0)], config=cfg)
    statuses = []

    def qp_solve(q, J, twist):
        qd, status = qp.solve(q, J, twist)
        statuses.append(status[0])
        return qd

    def min_distance(qs):
        p0, p1 = capsule_segments(caps, CHAIN.link_frames(qs[:, 0])[0])
        d, slack = sampled_distance(p0, p1, radius, box_c, box_h)
        return (d - slack).min(), d.min()

    dls_q = _drive(lambda q, J, tw: dls_ik(J, tw, 0.05), home, target, 300)
    assert min_distance(dls_q)[1] < -0.01                       # DLS: the palm goes 1 cm or more into the box
    qp_q = _drive(qp_solve, home, target, 300)
    assert all(s == QPStatus.OK for s in statuses)
    lower_bound, _ = min_distance(qp_q)
    assert lower_bound >= cfg.min_distance - 1e-3              # >= 1 cm, to 1 mm (linearisation)
    palm_z = mat_to_pose(CHAIN.fk(qp_q[:, 0]))[:, 2]
    assert palm_z[-1] < palm_z[0] - 0.03                       # it did move down to the box


def test_infeasible_constraints_give_zero_velocity_and_a_status():
    caps = arm_capsules(SPEC, CHAIN)
    k = next(i for i, c in enumerate(caps) if c.link == "link5")
    q = SPEC.arm_home[None]
    p0, p1 = capsule_segments(caps[k:k + 1], CHAIN.link_frames(q)[0])
    mid, r = ((p0 + p1) / 2)[0, 0], caps[k].radius
    # Two spheres either side of the link, each 2 mm from its surface (< min_distance 1 cm): the damper
    # asks the link to move away from both at once, which no joint velocity does.
    axis = (p1 - p0)[0, 0] / np.linalg.norm(p1 - p0)
    side = np.cross(axis, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    spheres = [Sphere(mid + s * side * (r + 0.002 + 0.01), 0.01) for s in (1, -1)]
    qp = QPArmController(CHAIN, 2, LOWER, UPPER, QD_MAX, H, capsules=caps[k:k + 1], obstacles=spheres)
    _, J = CHAIN.fk_and_jacobian(np.repeat(q, 2, axis=0))
    twist = np.array([[0.1, 0, 0, 0, 0, 0], [np.nan, 0, 0, 0, 0, 0]])
    qd, status = qp.solve(np.repeat(q, 2, axis=0), J, twist)
    assert status[0] == QPStatus.INFEASIBLE and status[1] == QPStatus.INVALID_INPUT
    np.testing.assert_array_equal(qd, 0.0)


def _controller(config: LowLevelConfig, **kwargs) -> LowLevelController:
    c = LowLevelController(CHAIN, 3, 20, LOWER, UPPER, QD_MAX, 2.5, 0.2, config=config, **kwargs)
    c.reset(None, np.tile(SPEC.home, (3, 1)))
    return c


def test_dls_path_is_bit_identical_and_qp_is_selected_by_the_config():
    target = mat_to_pose(CHAIN.fk(np.tile(SPEC.arm_home, (3, 1))))
    target[:, :3] += rng.uniform(-0.01, 0.01, (3, 3))     # slow twists: no velocity bound active
    cmd, hand = ArmCommand(target, np.zeros(3, bool)), np.tile(SPEC.hand.pregrasp, (3, 1))
    cfg = LowLevelConfig()
    q_seq, _ = _controller(cfg).step(cmd, hand, np.tile(SPEC.arm_home, (3, 1)))
    # The training path, written out: bounded twist at the previous command, DLS, integration.
    q0 = np.tile(SPEC.arm_home, (3, 1))
    T, J = CHAIN.fk_and_jacobian(q0)
    tw = bounded_twist(pose_error(mat_to_pose(T), target), cfg.max_linear, cfg.max_angular,
                       cfg.linear_slowdown, cfg.angular_slowdown)
    ref, _ = arm_command_sequence(q0, dls_ik(J, tw, cfg.damping), cfg.dt, cfg.nstep, LOWER, UPPER, QD_MAX)
    np.testing.assert_array_equal(q_seq[:, :, :7], ref)
    qp_ctrl = _controller(LowLevelConfig(arm_controller="qp"))
    q_qp, _ = qp_ctrl.step(cmd, hand, q0)
    assert np.all(qp_ctrl.arm_status == QPStatus.OK)
    np.testing.assert_allclose(q_qp[:, :, :7], ref, atol=1e-6)     # no active constraint: the DLS answer
    with pytest.raises(ValueError, match="arm_controller"):
        LowLevelConfig(arm_controller="pinv")
    with pytest.raises(ValueError, match="qp_arm"):
        _controller(cfg, qp_arm=qp_ctrl.qp_arm)


def test_bench_qp_command_times_converged_steps(tmp_path, capsys):
    """`bgr bench --qp`: every timed step is one the QP solved (status OK), and its figures land in bench.json."""
    import json

    from bgr.cli import main

    assert main(["bench", "--qp", "--qp-steps", "40", "--out", str(tmp_path)]) == 0
    result = json.loads((tmp_path / "bench.json").read_text())
    assert result["steps"] == 40 and sum(result["status"].values()) == 40
    assert result["status"]["OK"] == 40
    assert 0 < result["osqp_ms"]["median"] <= result["osqp_ms"]["p99"]
    assert result["step_ms"]["median"] >= result["osqp_ms"]["median"]
    assert "median" in capsys.readouterr().out
