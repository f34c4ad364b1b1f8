"""Reports cite package files by their place in the package (the same string on every machine)."""

from pathlib import Path

import bgr
import bgr.robots
from bgr.provenance import report_path


def test_package_files_are_cited_from_the_package_root():
    student = Path(bgr.__file__).parent / "policies" / "bgr-default" / "student.pt"
    robot = Path(bgr.robots.__path__[0]) / "default.yaml"
    assert report_path(student) == "bgr/policies/bgr-default/student.pt"
    assert report_path(robot) == "bgr/robots/default.yaml"


def test_other_files_are_cited_as_given(tmp_path):
    mine = tmp_path / "runs" / "policy.pt"
    assert report_path(mine) == str(mine)
    assert report_path("runs/policy.pt") == "runs/policy.pt"
