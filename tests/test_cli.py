"""The bgr command line: backend refusal, robot checks, and the evaluation report's stable keys."""

import json
import subprocess
import sys

import pytest

from bgr.backends import available_backends
from bgr.cli import main


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "bgr.cli", *args], capture_output=True, text=True, timeout=600)


def test_unknown_backend_is_refused_with_the_available_list(capsys):
    assert main(["eval", "--backend", "bulletproof", "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "unknown backend 'bulletproof'" in err
    for name in available_backends():
        assert name in err


@pytest.mark.parametrize("command", ["train", "distill"])
def test_unknown_mixed_engine_is_refused_before_the_run_starts(tmp_path, command, capsys):
    """--mix-backends engines are checked like --backend: named in the error, nothing written."""
    out = tmp_path / "run"
    extra = ["--teacher", str(tmp_path / "t.pt")] if command == "distill" else []
    assert main([command, "--backend", "mujoco", "--mix-backends", "bulletproof", "--out", str(out), *extra]) == 2
    assert "unknown backend 'bulletproof'" in capsys.readouterr().err
    assert not out.exists()


def test_robots_check_prints_a_summary(capsys):
    assert main(["robots", "check", "default"]) == 0
    text = capsys.readouterr().out
    assert "DoF: 27 (arm 7 + hand 20)" in text
    assert "total mass" in text


def test_robots_check_names_file_and_field_of_a_bad_yaml(tmp_path, capsys):
    bad = tmp_path / "typo.yaml"
    from importlib.resources import files

    text = (files("bgr.robots") / "default.yaml").read_text()
    bad.write_text(text + "hand:\n  vmax: 2.5\n")
    assert main(["robots", "check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "typo.yaml" in err and "vmax" in err


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["mujoco"])
def test_eval_writes_results_with_stable_keys(tmp_path, backend):
    out = run_cli("eval", "--backend", backend, "--policy", "scripted", "--episodes", "2", "--seed", "0",
                  "--threads", "1", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    assert "objects grasped" in out.stdout
    results = json.loads((tmp_path / "results.json").read_text())
    for key in ("episodes", "objects_grasped", "per_attempt_success", "time_to_hold_s", "physics_faults",
                "backend", "policy", "robot", "seed"):
        assert key in results
    assert results["episodes"] == 2 and results["backend"] == backend and results["seed"] == 0
    for rate in ("objects_grasped", "per_attempt_success"):
        assert 0.0 <= results[rate] <= 1.0


@pytest.mark.slow
def test_eval_perturb_reaches_the_report(tmp_path):
    out = run_cli("eval", "--backend", "mujoco", "--policy", "scripted", "--episodes", "2", "--threads", "1",
                  "--perturb", "friction_factor=1.5", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["perturbation"]["friction_factor"] == 1.5
    assert "perturbation friction_factor=1.5" in out.stdout


@pytest.mark.parametrize("args, words", [
    (("--perturb", "friction=2"), "unknown field 'friction'"),
    (("--table2", "--perturb", "kp_factor=2"), "--perturb does not apply with --table2"),
])
def test_eval_perturb_errors_name_the_problem(args, words, capsys):
    assert main(["eval", "--policy", "scripted", "--episodes", "1", *args]) == 2
    assert words in capsys.readouterr().err


def test_evaluation_flags_state_the_evaluations_default_batch():
    """--num-envs help of every evaluating command names bgr.evaluate.DEFAULT_NUM_ENVS."""
    from bgr.cli import build_parser
    from bgr.cli.flags import EVAL_NUM_ENVS_HELP
    from bgr.evaluate import DEFAULT_NUM_ENVS

    assert f"at most {DEFAULT_NUM_ENVS})" in EVAL_NUM_ENVS_HELP
    parser = build_parser()
    for command in (["eval"], ["analyze-score"], ["ablate", "--out", "runs/ablate"]):
        args = parser.parse_args(command)
        assert args.num_envs == 0 and args.seed == 0 and args.threads == 0


def test_eval_arm_flags_reach_the_request_and_bad_mixes_are_refused(capsys):
    """--arm/--arm-controller/--scene/--smooth-arm land in the EvalRequest; a mix no arm module runs (the
    lightbulb without its bulb, an arm flag with --table2) exits 2 naming the flags."""
    from bgr.cli import build_parser
    from bgr.cli.evaluate import eval_request

    ns = build_parser().parse_args(["eval", "--arm", "fsm", "--arm-controller", "qp", "--scene", "obstacles",
                                    "--smooth-arm"])
    req = eval_request(ns)
    assert (req.arm, req.arm_controller, req.scene, req.smooth_arm) == ("fsm", "qp", "obstacles", True)
    assert eval_request(build_parser().parse_args(["eval"])).smooth_arm is None
    assert main(["eval", "--arm", "lightbulb", "--episodes", "1"]) == 2
    assert "--arm lightbulb" in (err := capsys.readouterr().err) and "needs scene 'bulb'" in err
    assert main(["eval", "--table2", "--arm-controller", "qp"]) == 2
    assert "--arm-controller does not apply with --table2" in capsys.readouterr().err


@pytest.mark.slow
def test_eval_pick_place_reports_its_arm_figures(tmp_path, capsys):
    """`bgr eval --arm pick-place --arm-controller qp --out`: results.json's arm figures name the module and
    controller, its placed rate is the share of fault-free episode records placed, report.md shows them."""
    assert main(["eval", "--arm", "pick-place", "--arm-controller", "qp", "--episodes", "2", "--num-envs", "2",
                 "--threads", "1", "--out", str(tmp_path)]) == 0
    assert "task success" in capsys.readouterr().out
    results = json.loads((tmp_path / "results.json").read_text())
    arm = results["arm_eval"]
    assert (arm["arm_module"], arm["arm_controller"], arm["arm_smoothing"]) == ("pick-place", "qp", True)
    valid = [o for o in results["outcomes"] if not o["physics_fault"]]
    assert arm["placed"] == pytest.approx(sum(o["placed"] for o in valid) / len(valid))
    report = (tmp_path / "report.md").read_text()
    assert "| arm module | pick-place, qp controller, scene table, Ruckig-smoothed |" in report
