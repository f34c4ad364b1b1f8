"""The CLI's error boundary (issue 21): a user mistake is one `bgr: error:` line naming the flag or file, exit 2,
no traceback; a closed pipe exits quietly; an internal error keeps its traceback and asks for a report."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from bgr.cli import main
from bgr.cli.main import REPORT_TO
from bgr.errors import BgrError


@pytest.fixture()
def bgr(capsys):
    """Run `bgr ARGS` in this process: (exit status, stderr)."""
    def run(*args: str) -> tuple[int, str]:
        status = main(list(args))
        return status, capsys.readouterr().err
    return run


def assert_user_error(result: tuple[int, str], *names: str) -> None:
    status, err = result
    assert status == 2, (status, err)
    assert "Traceback" not in err, err
    assert "error:" in err
    for name in names:
        assert name in err, (name, err)


def test_episodes_zero_or_negative_names_the_flag(bgr):
    assert_user_error(bgr("eval", "--episodes", "0"), "--episodes", "positive integer")
    assert_user_error(bgr("eval", "--episodes", "-3"), "--episodes")


def test_missing_objects_folder_names_it(bgr, tmp_path):
    missing = tmp_path / "no-such-folder"
    assert_user_error(bgr("eval", "--policy", "scripted", "--episodes", "1", "--objects", str(missing)), "--objects",
                      str(missing))


def test_empty_objects_folder_names_it(bgr, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert_user_error(bgr("eval", "--policy", "scripted", "--episodes", "1", "--objects", str(empty)), str(empty),
                      ".urdf")


def test_corrupt_policy_file_is_not_a_bgr_checkpoint(bgr, tmp_path):
    bad = tmp_path / "policy.pt"
    bad.write_bytes(b"\x00garbage, not a torch file")
    assert_user_error(bgr("eval", "--episodes", "1", "--policy", str(bad)), str(bad), "not a bgr checkpoint (")


def test_out_pointing_at_a_file_names_the_flag(bgr, tmp_path):
    target = tmp_path / "results.txt"
    target.write_text("in the way")
    assert_user_error(bgr("eval", "--policy", "scripted", "--episodes", "1", "--out", str(target)), "--out",
                      str(target), "expected a folder")


def test_shipped_student_of_a_robot_without_one_names_the_policy_and_robot(bgr, tmp_path):
    import shutil
    from importlib.resources import files

    robots = Path(str(files("bgr.robots")))
    shutil.copytree(robots / "default", tmp_path / "default")     # the description and synergy files it names
    other = tmp_path / "other.yaml"
    # Another hand (other servo gains): no shipped policy fits it (the same hand on any arm would find one).
    text = (robots / "default.yaml").read_text().replace("name: bgr-default", "name: other-robot")
    other.write_text(text + "hand:\n  kp: 4.0                    # N m/rad\n")
    assert_user_error(bgr("eval", "--episodes", "1", "--policy", "student", "--robot", str(other)), "--policy student",
                      "other-robot")


def test_robots_check_into_a_closed_pipe_exits_quietly():
    """The console-script path (`python -m bgr.cli`), its output cut short by `head`."""
    res = subprocess.run(f"{sys.executable} -m bgr.cli robots check default | head -1", shell=True,
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0
    assert res.stdout.startswith("robot ")
    assert "Traceback" not in res.stderr and "BrokenPipe" not in res.stderr, res.stderr


def test_user_error_in_process_returns_2_and_debug_shows_the_traceback(capsys, monkeypatch):
    assert main(["robots", "check", "no-such-robot.yaml"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("bgr: error: ") and "no-such-robot.yaml" in err and "Traceback" not in err
    assert main(["robots", "check", "no-such-robot.yaml", "--debug"]) == 2
    assert "Traceback" in capsys.readouterr().err
    monkeypatch.setenv("BGR_DEBUG", "1")
    assert main(["robots", "check", "no-such-robot.yaml"]) == 2
    assert "Traceback" in capsys.readouterr().err


def test_an_internal_error_keeps_its_traceback_and_asks_for_a_report(capsys, monkeypatch):
    import bgr.cli.robots

    def broken(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(bgr.cli.robots, "robot_summary", broken)
    assert main(["robots", "check", "default"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError: a bug" in err and REPORT_TO in err


@pytest.mark.parametrize("name", ["RobotSpecError", "ObjectImportError", "KinematicsError", "BackendUnavailable",
                                  "CheckpointError", "PostureFileError", "ThresholdsError", "TransferError"])
def test_the_user_error_types_derive_from_bgr_error(name):
    from bgr.backends import BackendUnavailable
    from bgr.kinematics import KinematicsError
    from bgr.learn.checkpoint import CheckpointError
    from bgr.objects.importer import ObjectImportError
    from bgr.postures import PostureFileError
    from bgr.robot.spec import RobotSpecError
    from bgr.transfer.cellstore import TransferError
    from bgr.transfer.thresholds import ThresholdsError

    assert issubclass(locals()[name], BgrError)
