"""Kill a `bgr` command from outside with SIGKILL at a moment derived from its observable progress (test-only).

The moment is "the Nth progress event, then a delay": events are lines of the command's stderr (e.g. `iter `
lines of `bgr train`) or files appearing under its output folder (e.g. transfer cells), N and the delay
come from a seeded RNG. Waiting for an event polls the log or the folder; no assertion depends on timing.
After the kill, `torn_files` reads every file a reader could open and names those that are not whole.
"""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

POLL_S = 0.02


@dataclass(frozen=True)
class KillAt:
    """Kill after the `events`th progress event (0: right after the start), `delay_s` later."""

    events: int
    delay_s: float


@dataclass(frozen=True)
class KillResult:
    killed: bool          # False: the command finished before the moment came
    returncode: int
    events_seen: int
    log: str


def bgr_argv(args: list[str]) -> list[str]:
    """The real entry point in a fresh interpreter (what the `bgr` console script runs)."""
    return [sys.executable, "-m", "bgr.cli", *args]


def run_to_end(args: list[str], cwd: Path, timeout: float = 900.0) -> subprocess.CompletedProcess:
    res = subprocess.run(bgr_argv(args), cwd=cwd, capture_output=True, text=True, timeout=timeout,
                         env={**os.environ, "PYTHONUNBUFFERED": "1"})
    if res.returncode != 0:
        raise AssertionError(f"bgr {' '.join(args)} exited {res.returncode}:\n{res.stderr[-4000:]}")
    return res


def count_lines(log: Path, prefix: str) -> int:
    try:
        return sum(1 for line in log.read_text(errors="replace").splitlines() if line.startswith(prefix))
    except FileNotFoundError:
        return 0


def count_files(folder: Path, pattern: str) -> int:
    return sum(1 for p in folder.glob(pattern) if not p.name.startswith("."))


def run_killed(args: list[str], cwd: Path, at: KillAt, progress, timeout: float = 900.0) -> KillResult:
    """Start `bgr ARGS`, wait until progress() (a count of events so far) reaches at.events, sleep at.delay_s,
    then SIGKILL it (unless it already ended)."""
    log = Path(cwd) / f".killed-{time.monotonic_ns()}.log"
    with open(log, "wb") as sink:
        proc = subprocess.Popen(bgr_argv(args), cwd=cwd, stdout=sink, stderr=subprocess.STDOUT,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"})
        deadline = time.monotonic() + timeout
        seen = 0
        try:
            while proc.poll() is None and time.monotonic() < deadline:
                seen = progress()
                if seen >= at.events:
                    break
                time.sleep(POLL_S)
            if proc.poll() is None and at.delay_s > 0:
                try:
                    proc.wait(timeout=at.delay_s)
                except subprocess.TimeoutExpired:
                    pass
            killed = proc.poll() is None
            if killed:
                proc.send_signal(signal.SIGKILL)
            rc = proc.wait()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    text = log.read_text(errors="replace")
    log.unlink()
    if not killed and rc != 0:
        raise AssertionError(f"bgr {' '.join(args)} failed on its own (exit {rc}):\n{text[-4000:]}")
    return KillResult(killed, rc, seen, text)


def torn_files(folder: Path) -> list[str]:
    """Files under `folder` a reader could open (hidden temporaries excluded) that are not whole: JSON that
    does not parse, a torch file that does not load, a ragged CSV, a PNG without its end chunk, bad UTF-8."""
    import torch

    torn = []
    for path in sorted(Path(folder).rglob("*")):
        if not path.is_file() or any(part.startswith(".") for part in path.relative_to(folder).parts):
            continue
        if path.parent.name == "tb":        # TensorBoard's event files: records with CRCs, read as a stream
            continue
        data = path.read_bytes()
        try:
            if path.suffix == ".json":
                json.loads(data)
            elif path.suffix == ".pt":
                torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
            elif path.suffix == ".csv":
                rows = list(csv.reader(io.StringIO(data.decode())))
                if rows and any(len(r) != len(rows[0]) for r in rows):
                    raise ValueError("ragged rows")
            elif path.suffix == ".png":
                if not (data.startswith(b"\x89PNG\r\n\x1a\n") and data.endswith(b"IEND\xaeB`\x82")):
                    raise ValueError("no PNG end chunk")
            elif path.suffix in (".md", ".html", ".txt"):
                data.decode()
        except Exception as err:    # any failure to read it whole is what this check reports
            torn.append(f"{path.relative_to(folder)}: {type(err).__name__}: {err}")
    return torn


def temporaries(folder: Path) -> list[str]:
    """Hidden temporaries of atomic writes that a kill left behind (never read; `.NAME.XXXX.tmp`)."""
    return sorted(str(p.relative_to(folder)) for p in Path(folder).rglob(".*.tmp"))
