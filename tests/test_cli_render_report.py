"""`bgr render --video` and `bgr report`: user errors exit 2 with `bgr: error:` (no traceback), the site is written."""

import re
import shutil
from pathlib import Path

import pytest

from bgr.cli import main

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results"


@pytest.mark.parametrize("argv, message", [
    (["render", "--video", "x.avi"], ".mp4 or .gif"),
    (["render", "--video", "x.gif", "--object", "teapot"], "not in object set 'default'"),
    (["render", "--video", "x.gif", "--engines", "mujoco,ode"], "ode not installed or unknown"),
    (["render", "--video", "x.gif", "--size", "big"], "expected WIDTHxHEIGHT"),
    (["render", "--video", "x.gif", "--size", "33x20"], "even width and height"),
    (["render", "--video", "x.gif", "--policy", "missing.pt"], "student, teacher, scripted or a checkpoint"),
    (["render", "--video", "x.gif", "--seconds", "0"], "--seconds: expected a finite number > 0"),
    (["render", "--policy", "student"], "need --video"),
    (["render", "--object", "teapot"], "not in the default set"),
    (["report", "no-such-dir", "--out", "site"], "is not a folder"),
])
def test_user_errors_exit_2_with_a_message(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    # bgr's own message, or argparse's for a flag its type refuses (`bgr render: error: argument ...`)
    assert re.search(r"^bgr( render| report)?: error: ", err, re.M) and message in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())                  # nothing written


def test_report_writes_an_index_and_pages(tmp_path, capsys):
    src = tmp_path / "transfer-quick"
    shutil.copytree(RESULTS / "transfer-quick", src)
    assert main(["report", str(src), "--out", str(tmp_path / "site")]) == 0
    assert (tmp_path / "site" / "index.html").is_file()
    assert (tmp_path / "site" / "transfer-quick" / "index.html").is_file()
    assert "1 pages" in capsys.readouterr().out


def test_report_of_a_folder_without_reports_is_a_user_error(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty"), "--out", str(tmp_path / "site")]) == 2
    assert "no report folders" in capsys.readouterr().err
