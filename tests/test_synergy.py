"""Synergy prior (Eq. 1): PCA fit against constructed spectra, posture files, `bgr synergy fit`, the shipped basis."""

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.linalg import subspace_angles

from bgr.cli import main
from bgr.control.synergy import SynergyBasis, choose_rank, fit_pca, project
from bgr.postures import PostureFileError, load_postures
from bgr.robot.loader import expanded_document, load_robot
from bgr.robot.urdf import read_urdf

ROBOTS = Path(__file__).resolve().parents[1] / "robots"
SPEC = load_robot("default")
HAND = SPEC.hand.group


def planted(M, n, sub_var, noise_var, seed=0):
    """Postures whose sample covariance is exactly W^T diag(sub_var) W + V^T diag(noise_var) V.

    W (k, n) and V (p, n) are orthonormal and mutually orthogonal; sample coefficients are centred and
    uncorrelated with exactly the given sample variances, so the spectrum is known in closed form.
    """
    rng = np.random.default_rng(seed)
    k, p = len(sub_var), len(noise_var)
    Q, _ = np.linalg.qr(rng.normal(size=(n, k + p)))
    W, V = Q[:, :k].T, Q[:, k:].T
    A = rng.normal(size=(M, k + p))
    U, _ = np.linalg.qr(A - A.mean(axis=0))            # centred, orthonormal columns
    coeff = U * np.sqrt((M - 1) * np.r_[sub_var, noise_var])
    mean = rng.uniform(-0.5, 0.5, n)
    return mean + coeff[:, :k] @ W + coeff[:, k:] @ V, mean, W


def test_fit_recovers_a_planted_affine_subspace_and_its_retained_variance():
    sub_var, noise_var = [0.9, 0.5, 0.2, 0.1], [1e-6] * 16
    X, mean, W = planted(300, 20, sub_var, noise_var)
    fit = fit_pca(X, k=4)
    np.testing.assert_allclose(fit.mean, mean, atol=1e-12)
    assert np.max(subspace_angles(fit.basis.T, W.T)) < 1e-6          # principal angles ~ 0
    expected = sum(sub_var) / (sum(sub_var) + sum(noise_var))
    assert fit.retained_variance == pytest.approx(expected, rel=1e-10)
    np.testing.assert_allclose(fit.variances, np.r_[sub_var, noise_var], rtol=1e-8, atol=1e-14)
    np.testing.assert_allclose(fit.std, np.sqrt(sub_var), rtol=1e-8)
    # Each retained direction separately: the planted variances in order (variances are distinct).
    np.testing.assert_allclose(np.abs(fit.basis @ W.T), np.eye(4), atol=1e-6)


def test_variance_threshold_picks_the_smallest_sufficient_k():
    spectrum = [5.0, 3.0, 1.0, 0.5, 0.5]              # cumulative 0.5, 0.8, 0.9, 0.95, 1.0
    for fraction, k in [(0.3, 1), (0.5, 1), (0.51, 2), (0.8, 2), (0.85, 3), (0.9, 3), (0.93, 4), (0.999, 5), (1.0, 5)]:
        assert choose_rank(spectrum, fraction) == k, fraction
    with pytest.raises(ValueError, match="0 < fraction <= 1"):
        choose_rank(spectrum, 0.0)
    # Through fit_pca, on data with exactly that spectrum (scaled; the other 7 directions empty).
    X, _, _ = planted(200, 12, np.array(spectrum) * 0.01, [0.0] * 7, seed=3)
    assert fit_pca(X, variance=0.85).rank == 3
    assert fit_pca(X, variance=0.95).rank == 4
    assert fit_pca(X, variance=0.951).rank == 5
    fit = fit_pca(X)                                   # default 0.9: exactly attained at k = 3
    assert fit.rank == 3 and fit.retained_variance == pytest.approx(0.9, rel=1e-6)
    with pytest.raises(ValueError, match="not both"):
        fit_pca(X, k=2, variance=0.9)


def random_postures(M, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(HAND.lower, HAND.upper, size=(M, HAND.dof))


def robot_copy(tmp_path: Path, synergy: str | None) -> Path:
    """The default robot YAML in tmp_path (absolute URDF path), hand.synergy replaced."""
    doc = expanded_document(ROBOTS / "default.yaml")     # parts expanded, file paths absolute
    doc["hand"]["synergy"] = synergy
    path = tmp_path / "myrobot.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_cli_fit_round_trip_writes_a_loadable_basis(tmp_path, capsys):
    Q = random_postures(40)
    # Named postures, two written as {joint: value} mappings in a shuffled joint order, the rest as lists.
    post = {f"p{m}": [float(v) for v in q] for m, q in enumerate(Q)}
    for m in (3, 7):
        order = np.random.default_rng(m).permutation(HAND.dof)
        post[f"p{m}"] = {HAND.joints[i]: float(Q[m, i]) for i in order}
    f = tmp_path / "postures.yaml"
    f.write_text(yaml.safe_dump({"postures": post}))
    out = tmp_path / "basis.npz"
    assert main(["synergy", "fit", "--postures", str(f), "--k", "3", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    B = SynergyBasis.from_npz(out)
    ref = fit_pca(Q, k=3)
    np.testing.assert_allclose(B.mean, ref.mean, atol=1e-12)
    np.testing.assert_allclose(B.basis, ref.basis, atol=1e-10)
    assert B.joints == HAND.joints
    assert f"k = 3 (given), retained variance = {ref.retained_variance:.4f}" in text
    # Default output: <yaml folder>/<yaml stem>/synergy.npz, and the robot YAML can point at it.
    yaml_file = robot_copy(tmp_path, None)
    assert main(["synergy", "fit", "--postures", str(f), "--robot", str(yaml_file), "--variance", "0.5"]) == 0
    default_out = tmp_path / "myrobot" / "synergy.npz"
    C = SynergyBasis.from_npz(default_out)
    assert C.rank == choose_rank(ref.variances, 0.5)
    spec = load_robot(robot_copy(tmp_path, "myrobot/synergy.npz"))
    assert spec.hand.synergy_file == default_out.resolve()
    np.testing.assert_allclose(spec.hand.synergy.basis, C.basis)
    # A CSV with a header in reversed joint order and an .npy of the same postures give the same fit.
    csv = tmp_path / "p.csv"
    csv.write_text(",".join(HAND.joints[::-1]) + "\n" + "\n".join(",".join(repr(float(v)) for v in q[::-1]) for q in Q))
    npy = tmp_path / "p.npy"
    np.save(npy, Q)
    for src in (csv, npy):
        o = tmp_path / f"{src.suffix[1:]}.npz"
        assert main(["synergy", "fit", "--postures", str(src), "--k", "3", "--out", str(o)]) == 0
        np.testing.assert_allclose(SynergyBasis.from_npz(o).basis, ref.basis, atol=1e-10)


def _expect(path, *words):
    with pytest.raises(PostureFileError) as info:
        load_postures(path, HAND.joints, HAND.lower, HAND.upper)
    msg = str(info.value)
    assert msg.startswith(f"{path}: "), msg
    for w in words:
        assert w in msg, msg


def test_malformed_posture_files_name_the_file_and_field(tmp_path, capsys):
    good = [float(v) for v in random_postures(1)[0]]

    def write(name, doc):
        p = tmp_path / name
        p.write_text(yaml.safe_dump(doc) if not isinstance(doc, str) else doc)
        return p

    _expect(write("short.yaml", {"postures": {"a": good, "b": good[:19]}}), "field 'postures.b'", "expected 20 values")
    bad_name = dict(zip(HAND.joints, good))
    bad_name["thumb_x"] = bad_name.pop(HAND.joints[4])
    _expect(write("name.yaml", {"postures": {"a": bad_name}}), "postures.a[", "unknown joint 'thumb_x'")
    missing = dict(zip(HAND.joints[1:], good[1:]))
    _expect(write("missing.yaml", {"postures": {"a": missing}}), "field 'postures.a'", HAND.joints[0])
    outside = list(good)
    outside[5] = float(HAND.upper[5]) + 0.1
    _expect(write("limits.yaml", {"postures": [good, outside]}), "field 'postures[1][5]'", "outside the limits",
            HAND.joints[5])
    _expect(write("nan.yaml", "postures:\n  a: [" + ", ".join(["0.0"] * 5 + [".nan"] + ["0.0"] * 14) + "]\n"),
            "field 'postures.a[5]'", "finite")
    _expect(write("text.yaml", {"postures": {"a": good[:3] + ["x"] + good[4:]}}), "field 'postures.a[3]'",
            "expected a number")
    _expect(write("dup.yaml", f"postures:\n  a: {good}\n  a: {good}\n"), "duplicate key 'a'")
    _expect(write("key.yaml", {"posture": {"a": good}}), "field 'posture'", "unknown field")
    np.save(tmp_path / "wide.npy", np.zeros((4, 21)))
    _expect(tmp_path / "wide.npy", "expected an array of shape (M, 20)", "(4, 21)")
    _expect(write("cell.csv", "0," * 19 + "0\n" + "0," * 2 + "abc," + "0," * 16 + "0\n"),
            "field 'line 2, column 3'", "'abc'")
    header = ",".join(HAND.joints[:19]) + ",nope\n" + ",".join(["0"] * 20) + "\n"
    _expect(write("header.csv", header), "field 'header[19]'", "unknown joint 'nope'")
    low = ",".join(HAND.joints) + "\n" + ",".join(["-0.5"] * 20) + "\n"       # joint 3 has lower limit 0
    _expect(write("low.csv", low), "field 'line 2, column 3 (finger_r_joint3)'", "outside the limits")
    _expect(write("p.txt", "1"), "unknown posture file type '.txt'")
    _expect(tmp_path / "absent.yaml", "posture file not found")
    # The CLI reports the same message and exits with status 2.
    assert main(["synergy", "fit", "--postures", str(tmp_path / "short.yaml")]) == 2
    assert f"{tmp_path / 'short.yaml'}: field 'postures.b'" in capsys.readouterr().err


def test_shipped_postures_lie_within_the_urdf_limits():
    model = read_urdf(ROBOTS / "default" / "bgr_hand.urdf")      # the URDF itself, not the spec
    doc = yaml.safe_load((ROBOTS / "default" / "postures.yaml").read_text())
    assert doc["joints"] == list(HAND.joints)
    Q = np.array(list(doc["postures"].values()))
    assert 60 <= Q.shape[0] <= 150 and Q.shape[1] == 20
    lo = np.array([model.joints[j].lower for j in HAND.joints])
    hi = np.array([model.joints[j].upper for j in HAND.joints])
    assert np.all(Q >= lo) and np.all(Q <= hi)
    assert len(set(map(tuple, Q))) == Q.shape[0]                      # no duplicate postures


def test_shipped_default_basis_is_the_fit_of_the_shipped_postures_and_pulls_them_less():
    B = SPEC.hand.synergy
    assert B is not None and SPEC.hand.synergy_file == (ROBOTS / "default" / "synergy.npz").resolve()
    assert B.dof == 20 and B.joints == HAND.joints
    data = load_postures(ROBOTS / "default" / "postures.yaml", HAND.joints, HAND.lower, HAND.upper)
    refit = fit_pca(data.q)                           # the shipped file is reproducible from the shipped postures
    assert refit.rank == B.rank and B.retained_variance >= 0.9
    np.testing.assert_allclose(B.basis, refit.basis, atol=1e-9)
    np.testing.assert_allclose(B.variances, refit.variances, rtol=1e-9)
    assert B.rank < 10                                # a low-dimensional manifold (k << n)
    # Projecting with beta = 1 moves the training postures far less than uniform random in-limit postures.
    train = np.linalg.norm(project(data.q, B, 1.0) - data.q, axis=1)
    rand = random_postures(500, seed=1)
    other = np.linalg.norm(project(rand, B, 1.0) - rand, axis=1)
    assert np.mean(train) < 0.5 * np.mean(other)
    # Mean squared residual of the training set = the discarded variance (PCA identity, (M - 1) / M scaled).
    M = data.q.shape[0]
    assert np.mean(train ** 2) == pytest.approx(B.variances[B.rank:].sum() * (M - 1) / M, rel=1e-9)


def test_env_uses_the_robot_basis_unless_told_otherwise():
    from bgr.envs.grasp_lift import GraspLiftEnv

    env = GraspLiftEnv("mujoco", num_envs=1, num_threads=1)
    try:
        assert env.synergy is env.robot.hand.synergy and env.synergy is not None
        assert env.cfg.beta == 0.5
    finally:
        env.close()
    env = GraspLiftEnv("mujoco", num_envs=1, num_threads=1, synergy=None)
    try:
        assert env.synergy is None
    finally:
        env.close()
    with pytest.raises(ValueError, match="'robot'"):
        GraspLiftEnv("mujoco", num_envs=1, num_threads=1, synergy="pca")
