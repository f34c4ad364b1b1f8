"""Transfer suite: Wilson interval, thresholds, certificate gate, resumable cells, a tiny MuJoCo run."""

import json
import logging
import math
import shutil
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import norm

from bgr.robot.loader import load_robot, resolve_robot
from bgr.tasks.grasp_lift.evaluation import EvalProtocol
from bgr.transfer import (CertificateError, default_certificate_path, default_thresholds, load_thresholds,
                          require_certificate, run_transfer, wilson_interval, write_certificate)
from bgr.transfer.cellstore import TransferError
from bgr.transfer.heatmap import matrix
from bgr.transfer.provenance import subject
from bgr.transfer.rules import judge
from bgr.transfer.suite import build_report
from bgr.transfer.sweep import NOMINAL, SWEEP, SWEEP_NAMES, Cell, plan_cells
from bgr.transfer.thresholds import ThresholdsError

ENGINES = ("mujoco", "pybullet", "sapien")


# ----------------------------------------------------------------------------- Wilson interval


def reference_wilson(k: int, n: int, confidence: float) -> tuple[float, float]:
    """Wilson (1927) in its (k + z^2/2) / (n + z^2) form, z from scipy (statsmodels' method='wilson')."""
    z = norm.ppf(1 - (1 - confidence) / 2)
    centre = (k + z * z / 2) / (n + z * z)
    half = z * math.sqrt(k * (n - k) / n + z * z / 4) / (n + z * z)
    return centre - half, centre + half


@pytest.mark.parametrize("k,n,conf", [(8, 10, 0.95), (1, 3, 0.95), (45, 50, 0.95), (186, 200, 0.95),
                                      (17, 64, 0.9), (5, 7, 0.99), (0, 20, 0.95), (20, 20, 0.95)])
def test_wilson_interval_matches_reference_formula(k, n, conf):
    low, high = wilson_interval(k, n, conf)
    ref_low, ref_high = reference_wilson(k, n, conf)
    assert low == pytest.approx(max(ref_low, 0.0), abs=1e-12)
    assert high == pytest.approx(min(ref_high, 1.0), abs=1e-12)
    assert low <= k / n <= high


@pytest.mark.parametrize("lost,gained", [(24, 5), (5, 24), (3, 3), (10, 0), (0, 1), (7, 12), (40, 31)])
def test_mcnemar_exact_matches_scipy_binomtest(lost, gained):
    from scipy.stats import binomtest

    from bgr.transfer.stats import mcnemar_exact

    expected = binomtest(min(lost, gained), lost + gained, 0.5).pvalue      # two-sided exact
    assert mcnemar_exact(lost, gained) == pytest.approx(expected, rel=1e-12)
    assert mcnemar_exact(0, 0) == 1.0
    with pytest.raises(ValueError, match="lost"):
        mcnemar_exact(-1, 3)


def test_paired_counts_pair_episodes_by_index_and_skip_faults():
    from bgr.transfer.suite import paired_counts

    def outcomes(flags, faults=()):
        return [{"episode": e, "success": f, "physics_fault": e in faults} for e, f in enumerate(flags)]

    reference = {"outcomes": outcomes([1, 1, 1, 0, 0, 1, 1, 0])}
    cell = {"outcomes": outcomes([1, 0, 0, 1, 0, 1, 0, 0][:6], faults=(5,))}   # 6 episodes, one faulted
    # pairs 0..4: (1,1) (1,0) (1,0) (0,1) (0,0) -> lost 2, gained 1; episode 5 is a fault
    assert paired_counts(reference, cell) == {"lost": 2, "gained": 1, "p_value": 1.0}
    assert paired_counts(reference, {"outcomes": []}) is None


def test_wilson_interval_textbook_values():
    # 8/10: (0.490, 0.943) (e.g. Newcombe 1998, and statsmodels' proportion_confint(8, 10, method="wilson")).
    low, high = wilson_interval(8, 10)
    assert (round(low, 3), round(high, 3)) == (0.490, 0.943)
    # 0/10 and 10/10: the "rule of three"-like bound 1 - 10 / (10 + z^2) = 0.2775.
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.27753), abs=1e-5)
    assert wilson_interval(10, 10) == pytest.approx((0.72247, 1.0), abs=1e-5)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    for bad in ((11, 10), (-1, 10), (2.5, 10)):
        with pytest.raises(ValueError):
            wilson_interval(*bad)
    with pytest.raises(ValueError, match="confidence"):
        wilson_interval(1, 2, 1.5)


# ----------------------------------------------------------------------------- thresholds


def test_shipped_thresholds_and_overrides(tmp_path):
    t = default_thresholds()
    assert t.min_retained_engine == 0.85          # issue 6's acceptance figure
    assert set(t.required_engines) == set(ENGINES) and t.require_full_sweep
    f = tmp_path / "t.yaml"
    f.write_text("min_retained_cell: 0.6\nmin_episodes_cell: 10\n")
    over = load_thresholds(f)
    assert (over.min_retained_cell, over.min_episodes_cell) == (0.6, 10)
    assert over.min_retained_engine == t.min_retained_engine     # fields not in the file keep the defaults
    assert over.looser_than(t) == ["min_retained_cell", "min_episodes_cell"]
    assert t.looser_than(over) == []


@pytest.mark.parametrize("text,field", [
    ("min_retained_cell: 1.5\n", "min_retained_cell"),
    ("max_fault_rate: high\n", "max_fault_rate"),
    ("min_episodes_nominal: 0\n", "min_episodes_nominal"),
    ("min_episodes_cell: 2.5\n", "min_episodes_cell"),
    ("required_engines: mujoco\n", "required_engines"),
    ("require_full_sweep: 1\n", "require_full_sweep"),
    ("min_retained_egine: 0.9\n", "min_retained_egine"),
])
def test_thresholds_errors_name_the_field(tmp_path, text, field):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ThresholdsError, match=f"{f}: field '{field}'"):
        load_thresholds(f)


def test_thresholds_file_errors(tmp_path):
    with pytest.raises(ThresholdsError, match="not found"):
        load_thresholds(tmp_path / "none.yaml")
    f = tmp_path / "list.yaml"
    f.write_text("- 1\n- 2\n")
    with pytest.raises(ThresholdsError, match="expected a mapping"):
        load_thresholds(f)


# ----------------------------------------------------------------------------- synthetic reports


@pytest.fixture(scope="module")
def spec():
    return load_robot("default")


def fake_result(successes: int, episodes: int, faults: int = 0) -> dict:
    """A cell result as cellrun.cell_figures makes it, for `successes` of the valid episodes."""
    valid = episodes - faults
    low, high = wilson_interval(successes, valid)
    return {"episodes": episodes, "valid_episodes": valid, "successes": successes, "success": successes / valid,
            "ci_low": low, "ci_high": high, "time_to_hold_s": 2.0, "physics_faults": faults,
            "fault_rate": faults / episodes, "per_attempt_success": 0.9, "wall_time_s": 1.0, "outcomes": []}


def full_results(rate: dict[str, float], cell_rate: float = 0.9, n_nominal: int = 200, n_cell: int = 64) -> list:
    """Nominal plus the whole sweep on every engine, success fractions given per engine."""
    out = [(Cell(e, NOMINAL, n_nominal), fake_result(round(rate[e] * n_nominal), n_nominal)) for e in ENGINES]
    out += [(Cell(e, p, n_cell), fake_result(round(cell_rate * n_cell), n_cell)) for e in ENGINES for p in SWEEP]
    return out


@pytest.fixture
def files(tmp_path):
    """A checkpoint file, the default robot's YAML copied, and another checkpoint and robot YAML."""
    ckpt = tmp_path / "policy.pt"
    ckpt.write_bytes(b"a checkpoint's bytes")
    other_ckpt = tmp_path / "other.pt"
    other_ckpt.write_bytes(b"another checkpoint's bytes")
    robot = tmp_path / "robot" / "default.yaml"
    robot.parent.mkdir()
    shutil.copy(resolve_robot("default"), robot)
    other_robot = tmp_path / "robot" / "edited.yaml"
    other_robot.write_text(robot.read_text() + "\n# kp of a finger changed\n")
    return ckpt, robot, other_ckpt, other_robot


def make_report(spec, ckpt, robot, results, thresholds=None):
    return build_report(results, subj=subject(ckpt, robot), spec=spec, objects="default", training_engine="mujoco",
                        training_engine_source="test", engines=ENGINES, quick=False, seed=0,
                        protocol=EvalProtocol(), thresholds=thresholds or default_thresholds())


PASSING = {"mujoco": 0.95, "pybullet": 0.90, "sapien": 0.88}


def test_report_drop_is_relative_to_the_training_engine(spec, files):
    ckpt, robot, *_ = files
    report = make_report(spec, ckpt, robot, full_results(PASSING, cell_rate=0.76))
    assert report["nominal"] == {"mujoco": 0.95, "pybullet": 0.90, "sapien": 0.88}
    sapien = next(c for c in report["cells"] if c["engine"] == "sapien" and c["perturbation"] == "nominal")
    assert sapien["drop"] == pytest.approx(1 - 0.88 / 0.95)
    cell = next(c for c in report["cells"] if c["perturbation"] == "kp x2")
    assert cell["success"] == pytest.approx(49 / 64) and cell["drop"] == pytest.approx(1 - (49 / 64) / 0.95)
    rows, cols, m = matrix(report, "success")
    assert rows == list(ENGINES) and cols[0] == "nominal" and cols[1:] == list(SWEEP_NAMES)
    assert m[rows.index("sapien"), 0] == pytest.approx(0.88)


def test_rules_name_the_failing_cells(spec, files):
    ckpt, robot, *_ = files
    results = full_results(PASSING)
    # pybullet loses 0.70 / 0.95 = 74 % of MuJoCo's nominal success; one sapien cell keeps 30/64 = 49 %;
    # one mujoco cell faults in 3 of 64 episodes (4.7 % > 2 %).
    results[1] = (results[1][0], fake_result(140, 200))
    i = next(i for i, (c, _) in enumerate(results) if (c.engine, c.name) == ("sapien", "mass x2"))
    results[i] = (results[i][0], fake_result(30, 64))
    j = next(i for i, (c, _) in enumerate(results) if (c.engine, c.name) == ("mujoco", "latency 1"))
    results[j] = (results[j][0], fake_result(55, 64, faults=3))
    v = make_report(spec, ckpt, robot, results)["verdict"]
    by = {r["rule"]: r for r in v["rules"]}
    assert not v["passed"]
    assert [r for r in by if not by[r]["passed"]] == ["engine_retained", "cell_retained", "physics_faults"]
    assert by["engine_retained"]["failures"][0].startswith("pybullet:")
    assert by["cell_retained"]["failures"] == ["sapien/mass x2: retained 49.3 % < 75.0 %"]
    assert by["physics_faults"]["failures"][0].startswith("mujoco/latency 1: 3/64")


def test_plan_of_named_perturbations_or_none():
    cells = plan_cells(ENGINES, "mujoco", perturbations=("friction x0.5", "kp x2"))
    assert [(c.engine, c.name) for c in cells[:len(ENGINES)]] == [(e, "nominal") for e in ENGINES]
    assert [c.name for c in cells[len(ENGINES):]] == ["kp x2", "friction x0.5"] * len(ENGINES)   # sweep order
    nominal_only = plan_cells(ENGINES, "mujoco", nominal_episodes=200, perturbations=("none",))
    assert [(c.engine, c.name, c.episodes) for c in nominal_only] == [(e, "nominal", 200) for e in ENGINES]
    with pytest.raises(ValueError, match="expected 'none' or names"):
        plan_cells(ENGINES, "mujoco", perturbations=("friction x3",))


def test_quick_plans_never_certify():
    cells = plan_cells(ENGINES, "mujoco", quick=True)
    fake = [{"engine": c.engine, "perturbation": c.name, "episodes": c.episodes, "retained": 1.0,
             "fault_rate": 0.0} for c in cells]
    v = judge({e: 0.9 for e in ENGINES}, fake, "mujoco", default_thresholds())
    failed = {r["rule"] for r in v["rules"] if not r["passed"]}
    assert failed == {"coverage", "evidence"}


# ----------------------------------------------------------------------------- certificate


def test_certificate_accepted_for_its_checkpoint_and_robot(spec, files):
    ckpt, robot, *_ = files
    report = make_report(spec, ckpt, robot, full_results(PASSING))
    assert report["verdict"]["passed"]
    path = write_certificate(report, default_thresholds(), default_certificate_path(ckpt))
    cert = require_certificate(ckpt, robot)          # found beside the checkpoint
    assert cert.passed and not cert.overridden and cert.path == path
    assert cert.data["checkpoint"]["sha256"] == subject(ckpt, robot).checkpoint_sha256
    assert require_certificate(str(ckpt), str(robot), path).passed


def test_certificate_refused_when_missing_or_for_another_checkpoint_or_robot(spec, files):
    ckpt, robot, other_ckpt, other_robot = files
    path = write_certificate(make_report(spec, ckpt, robot, full_results(PASSING)), None, ckpt.parent / "c.json")
    with pytest.raises(CertificateError, match="no transfer certificate"):
        require_certificate(ckpt, robot)               # nothing beside the checkpoint
    with pytest.raises(CertificateError, match="another checkpoint"):
        require_certificate(other_ckpt, robot, path)
    with pytest.raises(CertificateError, match="another robot YAML"):
        require_certificate(ckpt, other_robot, path)
    # The checkpoint file itself changed after certification (retrained in place): refused.
    ckpt.write_bytes(b"a checkpoint's bytes, retrained")
    with pytest.raises(CertificateError, match="another checkpoint"):
        require_certificate(ckpt, robot, path)


def test_certificate_refused_when_tampered(spec, files):
    ckpt, robot, *_ = files
    results = full_results(PASSING)
    results[2] = (results[2][0], fake_result(120, 200))                 # sapien 60 %: the report fails
    path = write_certificate(make_report(spec, ckpt, robot, results), None, ckpt.parent / "c.json")
    data = json.loads(path.read_text())
    assert not data["passed"]
    cell = next(c for c in data["cells"] if c["engine"] == "sapien" and c["perturbation"] == "nominal")
    cell["success"] = 0.9                                               # edit a result
    path.write_text(json.dumps(data, indent=2))
    with pytest.raises(CertificateError, match="signature mismatch"):
        require_certificate(ckpt, robot, path)
    data["passed"] = True                                               # flip the verdict too, re-sign
    from bgr.transfer.certificate import signature_of
    data["signature"] = signature_of(data)
    path.write_text(json.dumps(data))
    with pytest.raises(CertificateError, match="inconsistent content"):
        require_certificate(ckpt, robot, path)


def test_certificate_refused_for_a_failing_report_or_loose_thresholds(spec, files, tmp_path):
    ckpt, robot, *_ = files
    results = full_results(PASSING)
    results[1] = (results[1][0], fake_result(140, 200))                 # pybullet keeps 74 % < 85 %
    report = make_report(spec, ckpt, robot, results)
    path = write_certificate(report, default_thresholds(), tmp_path / "fail.json")
    with pytest.raises(CertificateError, match=r"the report failed: engine_retained \(pybullet"):
        require_certificate(ckpt, robot, path)
    loose = replace(default_thresholds(), min_retained_engine=0.7)
    path = write_certificate(report, loose, tmp_path / "loose.json")
    assert json.loads(path.read_text())["passed"]                       # passes its own thresholds ...
    with pytest.raises(CertificateError, match="looser than required.*min_retained_engine"):
        require_certificate(ckpt, robot, path)                          # ... not the shipped ones
    assert require_certificate(ckpt, robot, path, minimum=loose).passed


def test_override_logs_a_warning_and_needs_a_reason(spec, files, caplog):
    ckpt, robot, *_ = files
    with pytest.raises(ValueError, match="reason"):
        require_certificate(ckpt, robot, override=True, reason="  ")
    with caplog.at_level(logging.WARNING, logger="bgr.transfer"):
        cert = require_certificate(ckpt, robot, override=True, reason="bench test, arm unpowered")
    assert cert.overridden and not cert.passed and "no transfer certificate" in cert.problem
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING and r.name == "bgr.transfer"]
    assert len(warnings) == 1
    assert "OVERRIDE" in warnings[0].getMessage() and "bench test, arm unpowered" in warnings[0].getMessage()


def test_cli_verify(spec, files, capsys):
    from bgr.cli import main

    ckpt, robot, other_ckpt, _ = files
    path = write_certificate(make_report(spec, ckpt, robot, full_results(PASSING)), None, ckpt.parent / "c.json")
    assert main(["transfer", "--checkpoint", str(ckpt), "--robot", str(robot), "--verify", str(path)]) == 0
    assert main(["transfer", "--checkpoint", str(other_ckpt), "--robot", str(robot), "--verify", str(path)]) == 1
    assert "another checkpoint" in capsys.readouterr().err


# ----------------------------------------------------------------------------- resumable runs


class FakeEvaluate:
    """Stands in for bgr.evaluate.evaluate: success of episode e = rule(e, perturbation); counts calls.

    Default rule: (e mod 10) < 8 * kp_factor.
    """

    def __init__(self, fail_on: int | None = None, rule=None):
        self.calls, self.fail_on = [], fail_on
        self.rule = rule or (lambda e, p: (e % 10) < 8 * p.kp_factor)

    def __call__(self, engine, spec, policy, *, episodes, seed, threads, protocol, objects, perturbation):
        self.calls.append((engine, perturbation.name))
        if self.fail_on is not None and len(self.calls) == self.fail_on:
            raise KeyboardInterrupt          # the run is killed mid-way
        ok = [bool(self.rule(e, perturbation)) for e in range(episodes)]
        outcomes = [{"object_name": "box", "success": s, "time_to_hold_s": 2.0 if s else None, "attempts": 1,
                     "successful_attempts": int(s), "physics_fault": False, "episode": e} for e, s in enumerate(ok)]
        return {"outcomes": outcomes, "per_attempt_success": float(np.mean(ok)), "wall_time_s": 0.0,
                "perturbation": {"name": perturbation.name, **{k: v for k, v in vars(perturbation).items()
                                                                 if k != "name"}}}


@pytest.mark.slow
def test_rerun_with_the_same_out_skips_finished_cells(spec, tmp_path):
    kwargs = dict(objects="default", engines=("mujoco", "sapien"), episodes=10, nominal_episodes=20,
                  perturbations=("kp x0.5", "latency 1"), out=tmp_path / "run", progress=False)
    first = FakeEvaluate(fail_on=4)
    with pytest.raises(KeyboardInterrupt):
        run_transfer("student", spec, evaluate=first, **kwargs)
    assert len(list((tmp_path / "run" / "cells").rglob("*.json"))) == 3
    second = FakeEvaluate()
    report = run_transfer("student", spec, evaluate=second, **kwargs)
    # Plan order: nominal on each engine, then each engine's sweep; the 4th cell was cut off.
    assert second.calls == [("mujoco", "latency 1"), ("sapien", "kp x0.5"), ("sapien", "latency 1")]
    assert report["nominal"] == {"mujoco": 0.8, "sapien": 0.8}
    cell = next(c for c in report["cells"] if c["perturbation"] == "kp x0.5")
    assert cell["success"] == 0.4 and cell["drop"] == pytest.approx(0.5)
    third = FakeEvaluate()
    run_transfer("student", spec, evaluate=third, **kwargs)
    assert third.calls == []
    with pytest.raises(TransferError, match="another 'episodes'"):
        run_transfer("student", spec, evaluate=FakeEvaluate(), **{**kwargs, "episodes": 12})


def test_drop_is_paired_with_the_nominal_episodes_of_the_same_draws(spec, tmp_path):
    # Nominal: episodes 0-9 succeed, 10-39 fail (25 %). A 10-episode cell sees only draws 0-9; under
    # kp x2 it succeeds in 0-4: 50 % against the 100 % nominal of those draws, a drop of 50 % (not a gain).
    rule = lambda e, p: e < (5 if p.kp_factor == 2.0 else 10)
    report = run_transfer("student", spec, objects="default", engines=("mujoco",), episodes=10, nominal_episodes=40,
                          perturbations=("kp x2",), out=tmp_path / "r", progress=False,
                          evaluate=FakeEvaluate(rule=rule))
    nominal, cell = report["cells"]
    assert nominal["success"] == 0.25 and nominal["baseline"] == 0.25 and nominal["drop"] == 0.0
    assert cell["success"] == 0.5 and cell["baseline"] == 1.0 and cell["drop"] == pytest.approx(0.5)


# ----------------------------------------------------------------------------- end to end on MuJoCo


@pytest.mark.slow
def test_tiny_transfer_run_on_mujoco(spec, tmp_path):
    from bgr.evaluate import evaluate

    protocol = EvalProtocol(window_s=5.0)
    out = tmp_path / "t"
    report = run_transfer("student", spec, objects="default", engines=("mujoco",), episodes=2, nominal_episodes=2,
                          perturbations=("kp x2", "latency 2"), protocol=protocol, out=out, threads=1,
                          progress=False)
    data = json.loads((out / "transfer.json").read_text())
    assert set(data["nominal"]) == {"mujoco"}
    assert [c["perturbation"] for c in data["cells"]] == ["nominal", "kp x2", "latency 2"]
    for c in data["cells"]:
        for key in ("engine", "perturbation", "success", "ci_low", "ci_high", "episodes", "time_to_hold_s",
                    "physics_faults", "drop"):
            assert key in c
        assert c["episodes"] == 2 and c["ci_low"] <= c["success"] <= c["ci_high"]
    assert data["checkpoint_sha256"] == subject("student", spec).checkpoint_sha256
    assert data["versions"]["engines"]["mujoco"] and data["versions"]["torch"]
    # The nominal cell is an ordinary evaluation with the same seed: the same outcome.
    direct = evaluate("mujoco", spec, str(subject("student", spec).checkpoint), episodes=2, seed=0, threads=1,
                      protocol=protocol, objects="default")
    assert data["nominal"]["mujoco"] == direct["objects_grasped"]
    for png in ("transfer_success.png", "transfer_drop.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "## Certificate rules: FAIL" in (out / "transfer.md").read_text()
    with pytest.raises(CertificateError, match="coverage"):   # 2 episodes, one engine: never certifies
        require_certificate("student", spec, out / "certificate.json")
    assert report["verdict"] == data["verdict"]
