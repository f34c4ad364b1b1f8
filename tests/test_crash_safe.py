"""Crash-safe runs (issue 21, part 4): each long-running command killed with SIGKILL at a seeded moment of its
progress, then resumed or run again, ends with the files of an uninterrupted run, and no file a reader can
open is ever half-written. One trial per command here; `python -m tests._support.kill_trials --trials 10`
runs the long series of docs/reliability.md."""

from __future__ import annotations

import json
import random

import pytest

from _support.kill_trials import commands, kill_moment, reference_of, run_trial
from _support.killer import temporaries, torn_files
from bgr.io import atomic_write_json, remove_temporaries


def test_torn_files_names_each_kind_of_half_written_file(tmp_path):
    """The reader's check can fail: a cut JSON, CSV, PNG and torch file are each named; whole ones are not."""
    import torch

    whole = {"a.json": json.dumps({"x": [1, 2, 3]}).encode(), "b.csv": b"index,value\n1,2\n2,3\n",   # cut at 2/3: a row of one field
             "c.png": b"\x89PNG\r\n\x1a\n" + b"\x00" * 20 + b"IEND\xaeB`\x82"}
    buf = __import__("io").BytesIO()
    torch.save({"w": torch.arange(1000.0)}, buf)
    whole["d.pt"] = buf.getvalue()
    for name, data in whole.items():
        (tmp_path / name).write_bytes(data)
    assert torn_files(tmp_path) == []
    for name, data in whole.items():
        (tmp_path / name).write_bytes(data[: len(data) * 2 // 3])
    assert [t.split(":")[0] for t in torn_files(tmp_path)] == sorted(whole)


def test_a_killed_writer_leaves_only_a_hidden_temporary_that_resume_removes(tmp_path):
    atomic_write_json(tmp_path / "checkpoint.json", {"iteration": 1})
    (tmp_path / ".checkpoint.json.abc123.tmp").write_bytes(b'{"iteration": 2, "wei')   # killed before the rename
    assert torn_files(tmp_path) == [] and temporaries(tmp_path) == [".checkpoint.json.abc123.tmp"]
    assert [p.name for p in remove_temporaries(tmp_path, ["checkpoint.json"])] == [".checkpoint.json.abc123.tmp"]
    assert temporaries(tmp_path) == [] and json.loads((tmp_path / "checkpoint.json").read_text()) == {"iteration": 1}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(commands()))
def test_a_killed_command_recovers_to_the_uninterrupted_result(name, tmp_path):
    cmd = commands()[name]
    reference = reference_of(cmd, tmp_path)
    trial = run_trial(cmd, reference, tmp_path / "trial", kill_moment(cmd, random.Random(f"crash-safe {name}")))
    assert trial.killed, f"{name} finished before the kill moment {trial.at}: the trial proves nothing"
    assert trial.torn_after_kill == [] and trial.torn_after_recovery == []
    assert trial.different == [], f"after {trial.recovery} these differ from an uninterrupted run"
