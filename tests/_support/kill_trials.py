"""Crash-safe runs (issue 21, part 4): `bgr train`, `distill`, `eval --out`, `transfer` and `ablate` killed
with SIGKILL at seeded moments, then resumed (or run again), must end with the results of an uninterrupted
run, and no file a reader can open may ever be half-written.

    python -m tests._support.kill_trials --trials 10            # from the repository root; all five commands
    python -m tests._support.kill_trials --trials 2 --commands train eval

Each trial runs in its own folder with the same relative `--out out`, so the command lines (which the
results record) are the same. Timing fields (wall-clock, creation dates, throughput) are left out of the
comparison; everything else must be equal: tensors bit for bit, JSON value for value.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import random
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from .killer import KillAt, count_files, count_lines, run_killed, run_to_end, temporaries, torn_files

# Keys and metrics.csv columns that measure time, not results; a certificate's signature is a hash over its
# body, creation time included (certificate_body: every other field is a function of transfer.json).
TIMING_KEYS = {"wall_time_s", "wall_s", "created", "cells_wall_time_s", "finished_at", "load_average", "signature"}
TIMING_COLUMNS = ("_s", "_per_s")


def _teacher() -> str:
    import bgr.policies

    return str(Path(bgr.policies.__path__[0]) / "bgr-default" / "teacher.pt")


TINY_RUN = ["--budget", "64", "--num-envs", "2", "--steps-per-env", "8", "--threads", "1", "--torch-threads", "1",
            "--checkpoint-minutes", "0", "--out", "out"]


@dataclass(frozen=True)
class Command:
    """A command under test: its tiny command line, what counts as progress, how a user recovers, its results."""

    name: str
    argv: tuple[str, ...]
    events: int                     # progress events of a whole run (kill moments are drawn among them)
    progress: str                   # "lines:PREFIX" of its output, or "files:GLOB" under out/
    resume: tuple[str, ...] = ()    # the recovery when out/config.json exists (else: the same command again)
    results: tuple[str, ...] = field(default=())   # files under out/ compared with the uninterrupted run

    def recovery(self, trial: Path) -> list[str]:
        return list(self.resume) if self.resume and (trial / "out" / "config.json").is_file() else list(self.argv)

    def counter(self, trial: Path, log_of):
        kind, _, what = self.progress.partition(":")
        if kind == "lines":
            return lambda: count_lines(log_of(), what)
        return lambda: count_files(trial / "out", what)


def commands() -> dict[str, Command]:
    eval_out = ("results.json", "report.md", "per_object.png")
    return {c.name: c for c in (
        Command("train", ("train", *TINY_RUN), 4, "lines:iter ", ("train", "--resume", "out"),
                ("checkpoint.pt", "policy.pt", "metrics.csv", "objects.csv", "config.json")),
        Command("distill", ("distill", "--teacher", _teacher(), *TINY_RUN), 4, "lines:iter ",
                ("distill", "--resume", "out"),
                ("checkpoint.pt", "policy.pt", "metrics.csv", "objects.csv", "config.json")),
        Command("eval", ("eval", "--policy", "student", "--episodes", "3", "--window", "3", "--num-envs", "1",
                         "--threads", "1", "--out", "out"), 3, "lines:[student static]", (), eval_out),
        Command("transfer", ("transfer", "--checkpoint", "student", "--engines", "mujoco", "--objects", "default",
                             "--episodes", "1", "--nominal-episodes", "2", "--perturbations", "kp x2", "latency 2",
                             "--window", "3", "--threads", "1", "--out", "out"), 3, "files:cells/**/*.json", (),
                ("transfer.json", "certificate.json", "cells")),
        Command("ablate", ("ablate", "--blocks", "controller", "--objects", "default", "--episodes", "1",
                           "--num-envs", "1", "--threads", "1", "--out", "out"), 5, "files:cells/*.json", (),
                ("table3.json", "cells")),
    )}


# ---------------------------------------------------------------------------------------------- comparison
def _feed(h, obj) -> None:
    """Hash `obj` canonically: dicts by sorted key (timing keys left out), tensors and arrays by their bytes."""
    import numpy as np
    import torch

    if isinstance(obj, dict):
        for k in sorted(obj, key=str):
            if k not in TIMING_KEYS:
                h.update(f"<{k}>".encode())
                _feed(h, obj[k])
    elif isinstance(obj, (list, tuple)):
        h.update(b"[")
        for v in obj:
            _feed(h, v)
        h.update(b"]")
    elif isinstance(obj, torch.Tensor):
        h.update(f"T{obj.dtype}{tuple(obj.shape)}".encode() + obj.detach().cpu().contiguous().numpy().tobytes())
    elif isinstance(obj, np.ndarray):
        h.update(f"A{obj.dtype}{obj.shape}".encode() + np.ascontiguousarray(obj).tobytes())
    else:
        h.update(repr(obj).encode())


def digest(path: Path) -> str:
    """The comparable content of one result file (or of every file in a folder)."""
    import torch

    if path.is_dir():
        return hashlib.sha256("".join(f"{p.relative_to(path)}={digest(p)};" for p in sorted(path.rglob("*"))
                                      if p.is_file() and not p.name.startswith(".")).encode()).hexdigest()
    h = hashlib.sha256()
    if path.suffix == ".pt":
        _feed(h, torch.load(path, map_location="cpu", weights_only=True))
    elif path.suffix == ".json":
        _feed(h, json.loads(path.read_text()))
    elif path.name == "metrics.csv":
        rows = list(csv.DictReader(io.StringIO(path.read_text())))
        _feed(h, [{k: v for k, v in r.items() if not k.endswith(TIMING_COLUMNS)} for r in rows])
    elif path.suffix == ".md":
        # report.md names the wall-clock of the run ("... s", "created ..."): those lines are left out.
        _feed(h, [line for line in path.read_text().splitlines() if "wall" not in line and "created" not in line])
    else:
        h.update(path.read_bytes())
    return h.hexdigest()


def results_of(cmd: Command, trial: Path) -> dict[str, str]:
    return {name: digest(trial / "out" / name) if (trial / "out" / name).exists() else "missing"
            for name in cmd.results}


# ---------------------------------------------------------------------------------------------- one trial
@dataclass
class Trial:
    command: str
    at: KillAt
    killed: bool
    events_seen: int
    torn_after_kill: list[str]
    torn_after_recovery: list[str]
    temporaries: list[str]
    different: list[str]
    recovery: str
    seconds: float

    @property
    def ok(self) -> bool:
        return not (self.torn_after_kill or self.torn_after_recovery or self.different)


def kill_moment(cmd: Command, rng: random.Random) -> KillAt:
    """Seeded: after 0..events-1 progress events, then 0-1.5 s (a moment inside the next stage or write)."""
    return KillAt(events=rng.randrange(cmd.events), delay_s=round(rng.uniform(0.0, 1.5), 3))


def run_trial(cmd: Command, reference: dict[str, str], trial: Path, at: KillAt) -> Trial:
    trial.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    log_of = lambda: max(trial.glob(".killed-*.log"), default=trial / ".none")  # noqa: E731
    res = run_killed(list(cmd.argv), trial, at, cmd.counter(trial, log_of))
    out = trial / "out"
    torn_kill = torn_files(out) if out.exists() else []
    left = temporaries(out) if out.exists() else []
    recovery = cmd.recovery(trial)
    run_to_end(recovery, trial)
    mine = results_of(cmd, trial)
    different = [k for k in reference if mine[k] != reference[k]]
    return Trial(cmd.name, at, res.killed, res.events_seen, torn_kill, torn_files(out), left, different,
                 "the same command again" if recovery == list(cmd.argv) else f"`bgr {' '.join(recovery)}`",
                 time.perf_counter() - t0)


def reference_of(cmd: Command, root: Path) -> dict[str, str]:
    folder = root / f"{cmd.name}-reference"
    folder.mkdir(parents=True)
    run_to_end(list(cmd.argv), folder)
    return results_of(cmd, folder)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests._support.kill_trials", description=__doc__.split("\n\n")[0])
    p.add_argument("--trials", type=int, default=10, help="kill trials per command; default: %(default)s")
    p.add_argument("--commands", nargs="+", default=list(commands()), choices=list(commands()))
    p.add_argument("--seed", type=int, default=0, help="seed of the kill moments; default: %(default)s")
    p.add_argument("--keep", type=Path, default=None, help="keep the trial folders here")
    ns = p.parse_args(argv)
    root = Path(tempfile.mkdtemp(prefix="bgr-kill-")) if ns.keep is None else ns.keep
    all_trials: list[Trial] = []
    try:
        for name in ns.commands:
            cmd = commands()[name]
            rng = random.Random(f"{ns.seed} {name}")      # a command's kill moments do not depend on the others
            reference = reference_of(cmd, root)
            for i in range(ns.trials):
                t = run_trial(cmd, reference, root / f"{name}-{i}", kill_moment(cmd, rng))
                all_trials.append(t)
                print(f"{name} trial {i}: kill after {t.at.events} events + {t.at.delay_s:.3f} s "
                      f"({'killed' if t.killed else 'finished first'}; {t.events_seen} seen), recovery "
                      f"{t.recovery}: {'identical' if not t.different else 'DIFFERENT ' + str(t.different)}"
                      f"{'; TORN ' + str(t.torn_after_kill + t.torn_after_recovery) if not t.ok else ''}"
                      f"; {len(t.temporaries)} temporaries left ({t.seconds:.0f} s)", flush=True)
    finally:
        if ns.keep is None:
            shutil.rmtree(root, ignore_errors=True)
    print()
    print(summary_table(all_trials))
    return 0 if all(t.ok for t in all_trials) else 1


def summary_table(trials: list[Trial]) -> str:
    lines = ["| command | trials | killed mid-run | recovery | identical results | torn files seen | "
             "temporaries left after a kill |", "|---|---|---|---|---|---|---|"]
    for name in dict.fromkeys(t.command for t in trials):
        ts = [t for t in trials if t.command == name]
        recoveries = " or ".join(sorted({t.recovery for t in ts}))
        lines.append(f"| `bgr {name}` | {len(ts)} | {sum(t.killed for t in ts)} | {recoveries} | "
                     f"{sum(not t.different for t in ts)} of {len(ts)} | "
                     f"{sum(len(t.torn_after_kill) + len(t.torn_after_recovery) for t in ts)} | "
                     f"{sum(len(t.temporaries) for t in ts)} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
