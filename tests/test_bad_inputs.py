"""Every `bgr` command against a table of bad inputs (issue 21, part 2): exit 2, one message naming the flag or
file, no traceback, refused before any simulation. The table lives in tests/_support/bad_inputs.py;
`python -m tests._support.bad_inputs` prints the figures of docs/reliability.md from the same cases."""

from __future__ import annotations

import subprocess
import sys

import pytest

from _support.bad_inputs import (CASES, SimulationStarted, argv_of, commands, materialize, no_simulation,
                                 running_as_root, verdict)
from bgr.cli import main


@pytest.fixture(scope="module")
def paths(tmp_path_factory):
    return materialize(tmp_path_factory.mktemp("bad-inputs"))


def test_the_table_covers_every_command_with_60_cases_or_more():
    assert len(CASES) >= 60
    assert set(commands()) - {c.command for c in CASES} == set()


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_a_named_error(case, paths, capsys, monkeypatch):
    if case.needs_unreadable and running_as_root():
        pytest.skip("running as root: chmod 000 does not stop root reading the file (the 'directory for a file' "
                    "cases cover an unopenable path)")
    monkeypatch.chdir(paths["tmp"])         # a default output folder would land here, not in the checkout
    with no_simulation():
        try:
            status = main(argv_of(case, paths))
        except SimulationStarted as started:
            pytest.fail(f"{case.id}: {started}")
    captured = capsys.readouterr()
    problem = verdict(case, paths, status, captured.out + captured.err)
    assert problem is None, problem


def test_the_guard_catches_a_command_that_simulates(paths, capsys, monkeypatch):
    """no_simulation itself: a valid evaluation is stopped when it builds its first world."""
    monkeypatch.chdir(paths["tmp"])
    with no_simulation(), pytest.raises(SimulationStarted, match="mujoco"):
        main(["eval", "--policy", "scripted", "--episodes", "1", "--threads", "1"])


# One argparse error, one error of a command's own checks, one of a file the library reads.
SUBPROCESS_CASES = [next(c for c in CASES if c.argv[:3] == want) for want in
                    (("eval", "--episodes", "0"), ("train", "--out", "{run}"), ("robots", "check", "{dir}"))]


@pytest.mark.parametrize("case", SUBPROCESS_CASES, ids=[c.id for c in SUBPROCESS_CASES])
def test_bad_input_through_the_real_entry_point(case, paths):
    """The same judgement through `python -m bgr.cli` (the console script's code path, a fresh interpreter)."""
    res = subprocess.run([sys.executable, "-m", "bgr.cli", *argv_of(case, paths)], capture_output=True, text=True,
                         timeout=300, cwd=paths["tmp"])
    problem = verdict(case, paths, res.returncode, res.stdout + res.stderr)
    assert problem is None, problem
