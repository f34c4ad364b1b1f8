"""Ferrari-Canny epsilon, Spearman rho and lift alignment against independent expectations; the recorder on MuJoCo.

Independent references used here: a hand derivation for the octahedral grasp, brute-force facet
enumeration over all 6-subsets of wrenches (no qhull), the support function minimised over directions
(dense sampling + SLSQP, no qhull), scipy.stats for ranks and Spearman's rho.
"""

import itertools

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.stats import rankdata, spearmanr

from bgr.metrics import ferrari_canny
from bgr.metrics.correlation import (align_at_lift, aligned_means, average_ranks, lift_index,
                                    rho_summary, spearman)
from bgr.metrics.ferrari_canny import contact_wrenches

OCTA = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)
TETRA = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float) / np.sqrt(3)
CUBE = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], dtype=float) / np.sqrt(3)
TRI = np.array([[np.cos(t), np.sin(t), 0.0] for t in 2 * np.pi * np.arange(3) / 3])
ORIGIN = np.zeros(3)


def sphere_grasp(points, mu, **kw):
    """Epsilon of contacts on the unit sphere at `points`, normals toward the centre, torque radius 1."""
    return ferrari_canny(points, -points, mu, ORIGIN, torque_radius=1.0, **kw)


def random_rotation(seed):
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def brute_force_epsilon(W):
    """Nearest facet by enumerating every hyperplane through 6 wrenches that supports all of them."""
    combos = np.array(list(itertools.combinations(range(len(W)), 6)))
    A = np.concatenate([W[combos], np.ones((len(combos), 6, 1))], axis=2)     # rows (w, 1): a.w + b = 0
    _, s, vt = np.linalg.svd(A)
    keep = s[:, -1] > 1e-9 * s[:, 0]                  # 6 affinely independent points: one hyperplane
    h = vt[keep, -1, :]
    a, b = h[:, :6], h[:, 6]
    n = np.linalg.norm(a, axis=1)
    a, b = a / n[:, None], b / n
    side = W @ a.T + b                                # signed distances of every wrench, per hyperplane
    below, above = np.all(side <= 1e-9, axis=0), np.all(side >= -1e-9, axis=0)
    b = np.where(above, -b, b)                        # orient supporting hyperplanes: all wrenches a.w + b <= 0
    facets = below | above
    d = -b[facets]                                    # origin's signed distance to each facet (inside: > 0)
    return float(max(d.min(), 0.0))


def support_min(W, samples=20000, refine=40, seed=0):
    """min over unit u of max_j u.w_j (the distance from the origin to the hull boundary if inside)."""
    rng = np.random.default_rng(seed)
    U = rng.normal(size=(samples, 6))
    U /= np.linalg.norm(U, axis=1, keepdims=True)
    H = (U @ W.T).max(axis=1)
    best = H.min()
    for u0 in U[np.argsort(H)[:refine]]:
        x0 = np.r_[u0, (W @ u0).max()]
        res = minimize(lambda x: x[6], x0, method="SLSQP", jac=lambda x: np.r_[np.zeros(6), 1.0],
                       constraints=[{"type": "ineq", "fun": lambda x: x[6] - W @ x[:6],
                                     "jac": lambda x: np.hstack([-W, np.ones((len(W), 1))])},
                                    {"type": "eq", "fun": lambda x: x[:6] @ x[:6] - 1.0,
                                     "jac": lambda x: np.r_[2 * x[:6], 0.0]}],
                       options={"ftol": 1e-12, "maxiter": 200})
        u = res.x[:6] / np.linalg.norm(res.x[:6])
        best = min(best, (W @ u).max())
    return float(best), float(H.min())


# ----------------------------------------------------------------------------- epsilon values
@pytest.mark.parametrize("mu", [0.2, 0.5, 1.0])
def test_octahedral_grasp_matches_the_hand_derivation(mu):
    # Contact on +x: edges f = (-1, mu cos a, mu sin a), torque p x f = mu (0, -sin a, cos a): every torque
    # has magnitude mu and lies perpendicular to its contact axis. The weakest disturbance is a pure torque
    # about a body diagonal u = (1, 1, 1)/sqrt(3): support mu max_a (cos a - sin a)/sqrt(3) = mu sqrt(2/3)
    # with 8 edges (a = -pi/4 is an edge), mu / sqrt(3) with 4 edges (a in multiples of pi/2).
    assert sphere_grasp(OCTA, mu) == pytest.approx(mu * np.sqrt(2 / 3), rel=1e-8)
    assert sphere_grasp(OCTA, mu, num_edges=4) == pytest.approx(mu / np.sqrt(3), rel=1e-8)


@pytest.mark.slow
def test_octahedral_grasp_with_four_edges_matches_brute_force_facets():
    W = contact_wrenches(OCTA, -OCTA, 0.5, ORIGIN, num_edges=4, torque_radius=1.0)
    assert sphere_grasp(OCTA, 0.5, num_edges=4) == pytest.approx(brute_force_epsilon(W), rel=1e-8)


@pytest.mark.parametrize("seed", [0, 1])
def test_rotated_tetrahedral_grasp_matches_brute_force_facets(seed):
    P = TETRA @ random_rotation(seed).T
    W = contact_wrenches(P, -P, 0.6, ORIGIN, num_edges=4, torque_radius=1.0)
    ref = brute_force_epsilon(W)
    assert ref > 0.1
    assert sphere_grasp(P, 0.6, num_edges=4) == pytest.approx(ref, rel=1e-8)


@pytest.mark.parametrize("seed", [3, 4])
def test_random_grasp_equals_the_minimum_of_the_support_function(seed):
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(5, 3))
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    center = np.array([0.05, -0.02, 0.01])
    W = contact_wrenches(P, -P, 0.7, center)
    eps = ferrari_canny(P, -P, 0.7, center)
    refined, sampled = support_min(W, seed=seed)
    assert eps > 0.05
    assert eps <= sampled + 1e-12          # sampled directions can only overestimate the minimum
    assert eps == pytest.approx(refined, rel=1e-6)


def test_octahedral_grasp_with_eight_edges_equals_the_support_minimum():
    W = contact_wrenches(OCTA, -OCTA, 0.5, ORIGIN, torque_radius=1.0)
    refined, _ = support_min(W)
    assert sphere_grasp(OCTA, 0.5) == pytest.approx(refined, rel=1e-6)


# ----------------------------------------------------------------------------- zero cases
@pytest.mark.parametrize("mu", [0.3, 1.0, 3.0])
def test_two_antipodal_point_contacts_give_zero(mu):
    # Every torque (p - c) x f is perpendicular to the contact axis: no torsion resistance, a 5-D wrench set.
    P = np.array([[0.04, 0.0, 0.0], [-0.04, 0.0, 0.0]])
    assert ferrari_canny(P, -P, mu, ORIGIN) == 0.0
    W = contact_wrenches(P, -P, mu, ORIGIN)
    assert np.allclose(W[:, 3], 0.0)


def test_contacts_all_on_one_side_give_zero():
    up = np.array([[0.3, 0.0, 1.0], [-0.3, 0.2, 1.0], [0.0, -0.3, 1.0], [0.2, 0.3, 1.0], [0.0, 0.0, 1.0]])
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    # With mu = 0.3 every edge pushes down (f_z < 0): no wrench can cancel a downward push.
    assert np.all(contact_wrenches(up, -up, 0.3, ORIGIN)[:, 2] < 0)
    assert ferrari_canny(up, -up, 0.3, ORIGIN) == 0.0
    # Four contacts on the top face of a box, any friction: every force has normal component 1 along -z.
    face = np.array([[0.02, 0.02, 0.03], [-0.02, 0.02, 0.03], [-0.02, -0.02, 0.03], [0.02, -0.02, 0.03]])
    assert ferrari_canny(face, np.tile([0.0, 0.0, -1.0], (4, 1)), 2.0, ORIGIN) == 0.0


def test_frictionless_contacts_on_a_sphere_give_zero():
    # Normals through the centre: zero torque for every wrench.
    assert sphere_grasp(OCTA, 0.0) == 0.0


def test_fewer_than_two_contacts_give_zero():
    assert ferrari_canny(np.zeros((0, 3)), np.zeros((0, 3)), 1.0, ORIGIN) == 0.0
    assert ferrari_canny(OCTA[:1], -OCTA[:1], 1.0, ORIGIN) == 0.0


# ----------------------------------------------------------------------------- invariance and ordering
def test_epsilon_is_invariant_to_object_scale_when_torques_use_the_object_radius():
    rng = np.random.default_rng(7)
    P = rng.normal(size=(6, 3))
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    ref = ferrari_canny(P, -P, 0.8, ORIGIN, torque_radius=1.0)
    center = np.array([0.4, -0.1, 0.75])
    for s in (0.02, 0.05, 3.0):
        assert ferrari_canny(center + s * P, -P, 0.8, center, torque_radius=s) == pytest.approx(ref, rel=1e-7)
        assert ferrari_canny(center + s * P, -P, 0.8, center) == pytest.approx(ref, rel=1e-7)   # default radius
    # A fixed radius does not scale: the small object resists far smaller torques.
    assert ferrari_canny(center + 0.02 * P, -P, 0.8, center, torque_radius=1.0) < 0.5 * ref


def test_epsilon_grows_with_friction():
    # The cone of mu1 < mu2 lies inside the cone of mu2 (each edge is a convex combination of two
    # wider edges), so the wrench hulls are nested.
    values = [sphere_grasp(TETRA, mu) for mu in (0.2, 0.5, 1.0)]
    assert 0 < values[0] < values[1] < values[2]


def test_epsilon_orders_three_four_and_six_well_spread_contacts():
    values = [sphere_grasp(P, 0.5) for P in (TRI, TETRA, OCTA)]
    assert 0 < values[0] < values[1] < values[2]


def test_adding_contacts_never_lowers_epsilon():
    values = [sphere_grasp(P, 0.5) for P in (OCTA[:4], OCTA, np.vstack([OCTA, CUBE]))]
    assert 0 < values[0] < values[1] < values[2]


def test_invalid_inputs_raise_naming_the_argument():
    with pytest.raises(ValueError, match="points"):
        ferrari_canny(np.zeros((3, 2)), np.zeros((3, 3)), 1.0, ORIGIN)
    with pytest.raises(ValueError, match="normals"):
        ferrari_canny(OCTA, -OCTA[:5], 1.0, ORIGIN)
    with pytest.raises(ValueError, match="non-finite"):
        ferrari_canny(np.full((6, 3), np.nan), -OCTA, 1.0, ORIGIN)
    with pytest.raises(ValueError, match="friction"):
        ferrari_canny(OCTA, -OCTA, -0.1, ORIGIN)
    with pytest.raises(ValueError, match="center"):
        ferrari_canny(OCTA, -OCTA, 1.0, np.zeros(2))
    with pytest.raises(ValueError, match="torque_radius"):
        ferrari_canny(OCTA, -OCTA, 1.0, ORIGIN, torque_radius=0.0)
    with pytest.raises(ValueError, match="num_edges"):
        ferrari_canny(OCTA, -OCTA, 1.0, ORIGIN, num_edges=2)
    with pytest.raises(ValueError, match="zero vector"):
        ferrari_canny(OCTA, np.zeros((6, 3)), 1.0, ORIGIN)


# ----------------------------------------------------------------------------- Spearman and alignment
@pytest.mark.parametrize("seed", range(5))
def test_spearman_matches_scipy_with_ties(seed):
    rng = np.random.default_rng(seed)
    x = rng.integers(0, 6, size=80).astype(float)          # many ties
    y = 0.5 * x + rng.integers(0, 4, size=80)
    assert np.allclose(average_ranks(x), rankdata(x))
    assert spearman(x, y) == pytest.approx(spearmanr(x, y).statistic, abs=1e-12)
    z = rng.normal(size=50)
    w = np.round(z + rng.normal(size=50), 1)
    assert spearman(z, w) == pytest.approx(spearmanr(z, w).statistic, abs=1e-12)


def test_spearman_of_constant_input_is_nan_and_monotone_maps_give_one():
    assert np.isnan(spearman(np.ones(10), np.arange(10)))
    assert np.isnan(spearman([1.0], [2.0]))
    x = np.linspace(0, 1, 30)
    assert spearman(x, np.exp(5 * x)) == pytest.approx(1.0)
    assert spearman(x, -x ** 3) == pytest.approx(-1.0)
    with pytest.raises(ValueError, match="same length"):
        spearman(np.arange(3), np.arange(4))


def test_align_at_lift_on_a_constructed_trajectory():
    lifting = np.array([0, 0, 0, 0, 0, 1, 1, 0, 1, 1, 1, 1], dtype=bool)   # lifts at step 5, drops, lifts again
    signal = np.arange(12, dtype=float) * 10
    k = lift_index(lifting)
    assert k == 5
    out = align_at_lift(signal, k, before=7, after=3)
    nan = np.nan
    expected = np.array([nan, nan, 0, 10, 20, 30, 40, 50, 60, 70, 80])
    assert np.array_equal(out, expected, equal_nan=True)
    assert out[7] == signal[k]
    late = align_at_lift(signal, 10, before=2, after=4)
    assert np.array_equal(late, [80, 90, 100, 110, nan, nan, nan], equal_nan=True)
    assert lift_index(np.zeros(5, bool)) is None
    assert np.all(np.isnan(align_at_lift(signal, None, 2, 2)))
    with pytest.raises(ValueError, match="lift_index"):
        align_at_lift(signal, 12, 1, 1)


def test_rho_summary_averages_within_episode_rho_per_cohort():
    t = np.arange(20, dtype=float)
    traces = [
        {"score": t, "epsilon": t ** 2},                       # success, rho +1
        {"score": t, "epsilon": np.r_[t[:10], t[:10]]},       # success, rho from scipy
        {"score": t, "epsilon": -t},                           # failure, rho -1
        {"score": t, "epsilon": np.zeros(20)},                 # failure, constant epsilon: excluded
    ]
    out = rho_summary(traces, [True, True, False, False])
    r2 = spearmanr(t, np.r_[t[:10], t[:10]]).statistic
    assert out["rho_success"] == pytest.approx((1.0 + r2) / 2)
    assert out["rho_failure"] == pytest.approx(-1.0)
    assert out["rho_all"] == pytest.approx((1.0 + r2 - 1.0) / 3)
    assert (out["n_success"], out["n_failure"], out["n_all"]) == (2, 1, 3)
    assert (out["excluded_success"], out["excluded_failure"], out["excluded_all"]) == (0, 1, 1)
    assert out["steps"] == 80
    assert np.isnan(rho_summary(traces[:2], [True, True])["rho_failure"])
    with pytest.raises(ValueError, match="success flags"):
        rho_summary(traces, [True])


def test_aligned_means_average_episodes_at_their_own_lift():
    def lift(n, k):
        return np.arange(n) >= k

    traces = [
        {"score": np.arange(6.0), "epsilon": np.arange(6.0) * 2, "lifting": lift(6, 2)},        # lifts at 2
        {"score": np.arange(8.0) + 10, "epsilon": np.zeros(8), "lifting": lift(8, 5)},        # lifts at 5
        {"score": np.ones(4), "epsilon": np.ones(4), "lifting": np.zeros(4, bool)},           # never lifts
        {"score": np.arange(5.0), "epsilon": -np.arange(5.0), "lifting": lift(5, 1)},         # failure
    ]
    out = aligned_means(traces, [True, True, True, False], before=2, after=3)
    nan = np.nan
    assert np.array_equal(out["lag"], np.arange(-2, 4))
    # success 1 around step 2: 0..5; success 2 around step 5: 13..17 then past its end.
    assert np.allclose(out["score_success"], [(0 + 13) / 2, (1 + 14) / 2, (2 + 15) / 2, (3 + 16) / 2, (4 + 17) / 2, 5])
    assert np.allclose(out["epsilon_success"], [0, 1, 2, 3, 4, 10])
    assert np.array_equal(out["count_success"], [2, 2, 2, 2, 2, 1])
    assert out["no_lift_success"] == 1 and out["no_lift_failure"] == 0
    assert np.array_equal(out["score_failure"], [nan, 0, 1, 2, 3, 4], equal_nan=True)
    assert np.array_equal(out["count_failure"], [0, 1, 1, 1, 1, 1])


# ----------------------------------------------------------------------------- recorder on MuJoCo
def test_recorder_on_mujoco_ball_in_a_closed_hand():
    from bgr.envs.grasp_lift import GraspLiftEnv
    from bgr.evaluate import SCRIPTED_LIFT_DELAY_S, evaluation_config, scripted_policy
    from bgr.metrics.recorder import QualityRecorder
    from bgr.objects.spec import ObjectSpec
    from bgr.tasks.grasp_lift.evaluation import EvalProtocol

    r = 0.03
    ball = ObjectSpec("ball", "sphere", (r,), mass=0.1)
    env = GraspLiftEnv("mujoco", "default", (ball,), num_envs=1, config=evaluation_config(EvalProtocol()),
                       arm="timer", lift_delay=SCRIPTED_LIFT_DELAY_S, synergy=None, num_threads=1)
    try:
        policy = scripted_policy(env)
        td = env.reset()
        rec = QualityRecorder(env)
        checked = 0
        for _ in range(40):
            td = env.step(policy(td))["next"]
            eps = rec.update(td)[0]
            c = env.backend.contacts(0)
            if len(c.points) >= 2:
                # Independent centre and radius: a sphere's COM is its centre, its gyration radius r.
                centre = env.backend.object_state()[0][0, :3]
                ref = ferrari_canny(c.points, c.normals, float(env.object_friction[0]), centre, torque_radius=r)
                assert eps == pytest.approx(ref, rel=1e-9, abs=1e-12)
                checked += 1
        tr = rec.traces()[0]
        assert len(tr["epsilon"]) == 40
        assert tr["contacts"][0] == 0 and tr["epsilon"][0] == 0.0      # hand open above the ball: no contact
        assert tr["epsilon"][-1] > 0.05                                  # closed hand, ball held: force closure
        assert tr["lifting"][-1] and not tr["lifting"][0]
        assert checked > 10
        assert rec.traces(lengths=np.array([7]))[0]["score"].shape == (7,)
    finally:
        env.close()


def test_recorder_centre_of_mass_of_a_scaled_mesh_object_matches_the_engine():
    from bgr.envs.grasp_lift import GraspLiftEnv
    from bgr.metrics.recorder import QualityRecorder
    from bgr.objects.library import default_objects
    from bgr.tasks.grasp_lift import GraspLiftConfig, Randomization

    mug = next(o for o in default_objects() if o.name == "mug_hull")     # hull COM away from its origin
    cfg = GraspLiftConfig(randomization=Randomization(object_scales=(1.2,), disturbance_probability=0.0))
    env = GraspLiftEnv("mujoco", "default", (mug,), num_envs=2, config=cfg, num_threads=1, seed=3)
    try:
        td = env.reset()
        td["action"] = env.action_spec.zero()
        rec = QualityRecorder(env)
        rec.update(env.step(td)["next"])
        be = env.backend
        assert np.allclose(be.object_assignment()[1], 1.2)
        # The engine's own COM (body_ipos: COM in the body frame), rotated into the world.
        from bgr.geometry import quat_apply
        pose, _ = be.object_state()
        ipos = np.array([be.model(i).body_ipos[be.layout.object_body] for i in range(2)])
        assert np.linalg.norm(ipos[0]) > 2e-3
        assert np.allclose(rec.object_centers(), pose[:, :3] + quat_apply(pose[:, 3:], ipos), atol=1e-6)

        class NoAssignment:      # a backend without object_assignment: the scale comes from the inertia
            def __init__(self, inner):
                self._inner = inner

            def __getattr__(self, name):
                if name == "object_assignment":
                    raise AttributeError(name)
                return getattr(self._inner, name)

        env.backend = NoAssignment(be)
        try:
            rec2 = QualityRecorder(env)
            rec2.update(env.step(td)["next"], active=np.array([True, False]))
            assert np.allclose(rec2.object_centers(), rec.object_centers(), atol=1e-6)
            tr = rec2.traces()
            assert np.isnan(tr[1]["epsilon"][0]) and tr[1]["contacts"][0] == -1
            assert np.isfinite(tr[0]["epsilon"][0])
        finally:
            env.backend = be
    finally:
        env.close()


@pytest.mark.slow
def test_analyze_score_cli_writes_strict_json_report_and_figure(tmp_path):
    import json

    from bgr.cli import main

    out = tmp_path / "score"
    assert main(["analyze-score", "--episodes", "2", "--num-envs", "2", "--threads", "1", "--window", "4",
                 "--objects", "default", "--out", str(out)]) == 0
    res = json.loads((out / "results.json").read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    assert {"rho_success", "rho_failure", "rho_all", "n_success", "excluded_all"} <= set(res["rho"])
    assert res["paper_rho"] == {"rho_success": 0.78, "rho_failure": 0.61, "rho_all": 0.77}
    assert len(res["aligned"]["lag"]) == len(res["aligned"]["score_success"]) == round(2 / 0.084) + round(6 / 0.084) + 1
    assert res["episodes"] == 2 and res["checkpoint_sha256"]
    assert "| success |" in (out / "report.md").read_text()
    png = (out / "score_epsilon.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
    assert (width, height) == (1100, 420)
