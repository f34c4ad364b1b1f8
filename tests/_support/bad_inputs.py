"""The table of bad inputs for every `bgr` command (issue 21, part 2) and how one case is run and judged.

Each case is a command line a user could type by mistake. Run in-process through `bgr.cli.main`, it must
exit 2 with one `bgr: error:` (or argparse usage) message that names the flag or file, print no
traceback, and fail before any simulation starts (a backend built while the case runs raises
SimulationStarted, which the CLI's error boundary does not catch).

`python -m tests._support.bad_inputs` (from the repository root) runs every case and prints the table
of docs/reliability.md; tests/test_bad_inputs.py runs the same cases under pytest.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Case:
    """One bad command line: argv with {placeholders} (see materialize), and the texts its message must name."""

    command: str          # the `bgr` command (sub-command included), as in `bgr --help`
    edge: str             # the kind of mistake: zero, negative, nan, wrong type, missing file, ...
    argv: tuple[str, ...]
    names: tuple[str, ...]
    needs_unreadable: bool = False   # chmod 000 blocks nobody when the tests run as root

    @property
    def id(self) -> str:
        return f"{self.command}: {' '.join(self.argv[len(self.command.split()):])}"


def _c(command: str, edge: str, args: str, *names: str, unreadable: bool = False) -> Case:
    return Case(command, edge, (*command.split(), *args.split()), tuple(names), unreadable)


# The flag or file each message must name; {placeholders} are the paths of materialize().
CASES: tuple[Case, ...] = (
    # ------------------------------------------------------------------ the table
    _c("eval", "zero", "--episodes 0", "--episodes", "positive integer"),
    _c("eval", "negative", "--episodes -3", "--episodes"),
    _c("eval", "missing file", "--policy scripted --episodes 1 --objects {missing}", "--objects", "{missing}"),
    _c("eval", "empty folder", "--policy scripted --episodes 1 --objects {empty}", "{empty}", ".urdf"),
    _c("eval", "corrupt file", "--episodes 1 --policy {garbage}", "{garbage}", "not a bgr checkpoint ("),
    _c("eval", "existing output", "--policy scripted --episodes 1 --out {file}", "--out", "{file}"),
    _c("eval", "foreign robot", "--episodes 1 --policy student --robot {other_robot}", "--policy student",
       "other-robot"),
    # ------------------------------------------------------------------ bgr eval
    _c("eval", "nan", "--episodes nan", "--episodes"),
    _c("eval", "wrong type", "--episodes many", "--episodes"),
    _c("eval", "zero", "--policy scripted --window 0", "--window"),
    _c("eval", "negative", "--policy scripted --window -5", "--window"),
    _c("eval", "nan", "--policy scripted --window nan", "--window"),
    _c("eval", "wrong type", "--window long", "--window"),
    _c("eval", "negative", "--policy scripted --num-envs -1", "--num-envs"),
    _c("eval", "negative", "--policy scripted --threads -2", "--threads"),
    _c("eval", "wrong type", "--seed x", "--seed"),
    _c("eval", "missing file", "--policy {missing}", "{missing}"),
    _c("eval", "directory for a file", "--policy {dir}", "{dir}"),
    _c("eval", "missing file", "--robot {missing}", "{missing}"),
    _c("eval", "directory for a file", "--robot {dir}", "{dir}"),
    _c("eval", "corrupt file", "--robot {garbage_yaml}", "{garbage_yaml}"),
    _c("eval", "unreadable file", "--robot {unreadable}", "{unreadable}", unreadable=True),
    _c("eval", "unknown name", "--backend nosuch", "nosuch"),
    _c("eval", "zero", "--policy scripted --task workspace --grid 0,3", "--grid"),
    _c("eval", "wrong type", "--policy scripted --task workspace --grid a,b", "--grid"),
    _c("eval", "reversed range", "--policy scripted --task workspace --extent 0.7,0.3,-0.3,0.3", "--extent"),
    _c("eval", "nan", "--policy scripted --task workspace --extent nan,0.7,-0.3,0.3", "--extent"),
    _c("eval", "negative", "--policy scripted --task dynamic --move-at -1", "--move-at"),
    _c("eval", "nan", "--policy scripted --task dynamic --move-at nan", "--move-at"),
    _c("eval", "negative", "--policy scripted --perturb kp_factor=-1", "--perturb", "kp_factor"),
    _c("eval", "nan", "--policy scripted --perturb kp_factor=nan", "--perturb", "kp_factor"),
    _c("eval", "unknown name", "--policy scripted --perturb stiffness=2", "--perturb", "stiffness"),
    _c("eval", "wrong type", "--policy scripted --perturb kp_factor", "--perturb"),
    _c("eval", "zero", "--table2 --dynamic-episodes 0", "--dynamic-episodes"),
    _c("eval", "negative", "--table2 --cell-episodes -1", "--cell-episodes"),
    _c("eval", "flag that does not apply", "--grid 3,3", "--grid"),
    _c("eval", "unknown name", "--task sideways", "--task"),
    # ------------------------------------------------------------------ bgr compare-backends
    _c("compare-backends", "unknown name", "--backends mujoco,nosuch", "nosuch"),
    _c("compare-backends", "zero", "--backends mujoco --episodes 0", "--episodes"),
    _c("compare-backends", "corrupt file", "--backends mujoco --policy {garbage}", "{garbage}"),
    _c("compare-backends", "existing output", "--backends mujoco --policy scripted --out {file}", "--out", "{file}"),
    _c("compare-backends", "missing file", "--backends mujoco --policy scripted --objects {missing}", "{missing}"),
    _c("compare-backends", "negative", "--backends mujoco --policy scripted --threads -1", "--threads"),
    # ------------------------------------------------------------------ bgr render
    _c("render", "directory for a file", "--out {dir}", "--out", "{dir}"),
    _c("render", "unknown name", "--object nosuch", "--object", "nosuch"),
    _c("render", "out of range", "--object 99", "--object"),
    _c("render", "wrong type", "--seed x", "--seed"),
    _c("render", "wrong type", "--video {tmp}/v.gif --size big", "--size"),
    _c("render", "zero", "--video {tmp}/v.gif --size 0x240", "--size"),
    _c("render", "zero", "--video {tmp}/v.gif --fps 0", "--fps"),
    _c("render", "nan", "--video {tmp}/v.gif --seconds nan", "--seconds"),
    _c("render", "negative", "--video {tmp}/v.gif --seconds -1", "--seconds"),
    _c("render", "wrong type", "--video {tmp}/v.txt", "{tmp}/v.txt", ".mp4"),
    _c("render", "corrupt file", "--video {tmp}/v.gif --policy {garbage}", "{garbage}"),
    _c("render", "unknown name", "--video {tmp}/v.gif --engines mujoco,nosuch", "nosuch"),
    _c("render", "missing file", "--video {tmp}/v.gif --objects {missing}", "{missing}"),
    # ------------------------------------------------------------------ bgr report
    _c("report", "missing file", "{missing} --out {tmp}/site", "{missing}"),
    _c("report", "file for a folder", "{file} --out {tmp}/site", "{file}"),
    _c("report", "existing output", "{dir} --out {file}", "--out", "{file}"),
    # ------------------------------------------------------------------ bgr bench
    _c("bench", "zero", "--num-envs 0", "--num-envs"),
    _c("bench", "negative", "--rounds -1", "--rounds"),
    _c("bench", "zero", "--seconds 0", "--seconds"),
    _c("bench", "nan", "--seconds nan", "--seconds"),
    _c("bench", "unknown name", "--backend nosuch", "nosuch"),
    _c("bench", "existing output", "--out {file}", "--out", "{file}"),
    # ------------------------------------------------------------------ bgr train
    _c("train", "zero", "--budget 0 --out {tmp}/t", "--budget"),
    _c("train", "negative", "--budget -5m --out {tmp}/t", "--budget"),
    _c("train", "nan", "--budget nan --out {tmp}/t", "--budget"),
    _c("train", "wrong type", "--budget soon --out {tmp}/t", "--budget"),
    _c("train", "zero", "--num-envs 0 --out {tmp}/t", "--num-envs"),
    _c("train", "negative", "--num-envs -4 --out {tmp}/t", "--num-envs"),
    _c("train", "zero", "--steps-per-env 0 --out {tmp}/t", "--steps-per-env"),
    _c("train", "nan", "--lr nan --out {tmp}/t", "--lr"),
    _c("train", "negative", "--lr -0.001 --out {tmp}/t", "--lr"),
    _c("train", "zero", "--epochs 0 --out {tmp}/t", "--epochs"),
    _c("train", "out of range", "--beta 1.5 --out {tmp}/t", "--beta"),
    _c("train", "nan", "--beta nan --out {tmp}/t", "--beta"),
    _c("train", "negative", "--threads -1 --out {tmp}/t", "--threads"),
    _c("train", "negative", "--torch-threads -1 --out {tmp}/t", "--torch-threads"),
    _c("train", "negative", "--critic-warmup -1 --out {tmp}/t", "--critic-warmup"),
    _c("train", "negative", "--checkpoint-minutes -1 --out {tmp}/t", "--checkpoint-minutes"),
    _c("train", "nan", "--checkpoint-minutes nan --out {tmp}/t", "--checkpoint-minutes"),
    _c("train", "unknown name", "--randomize stiffness=1,2 --out {tmp}/t", "--randomize", "stiffness"),
    _c("train", "reversed range", "--randomize object_friction=1.2,0.4 --out {tmp}/t", "--randomize",
       "object_friction"),
    _c("train", "wrong type", "--spawn a,b,c,d --out {tmp}/t", "--spawn"),
    _c("train", "reversed range", "--spawn 0.6,0.45,-0.1,0.1 --out {tmp}/t", "--spawn"),
    _c("train", "missing file", "--objects {missing} --out {tmp}/t", "{missing}"),
    _c("train", "held-out set", "--objects random --out {tmp}/t", "--objects", "random"),
    _c("train", "unknown name", "--mix-backends nosuch --out {tmp}/t", "nosuch"),
    _c("train", "missing file", "--init {missing} --out {tmp}/t", "--init", "{missing}"),
    _c("train", "corrupt file", "--init {garbage} --out {tmp}/t", "{garbage}"),
    _c("train", "existing output", "--out {file}", "--out", "{file}"),
    _c("train", "existing output", "--out {run}", "{run}", "--resume"),
    _c("train", "missing file", "--resume {missing}", "--resume", "{missing}"),
    _c("train", "corrupt file", "--resume {bad_run}", "--resume", "config.json"),
    _c("train", "corrupt file", "--resume {garbage_checkpoint_run}", "checkpoint.pt"),
    _c("train", "wrong kind of file", "--resume {run}", "--resume", "config.json"),
    _c("train", "file for a folder", "--resume {file}", "--resume", "{file}"),
    # ------------------------------------------------------------------ bgr curves
    _c("curves", "missing file", "{missing}", "{missing}"),
    _c("curves", "file for a folder", "{file}", "{file}"),
    _c("curves", "empty folder", "{empty}", "{empty}"),
    _c("curves", "corrupt file", "{bad_metrics_run}", "metrics.csv"),
    _c("curves", "zero", "{run} --window 0", "--window"),
    _c("curves", "directory for a file", "{run} --out {dir}", "--out", "{dir}"),
    # ------------------------------------------------------------------ bgr ship
    _c("ship", "missing file", "{missing} --as student", "{missing}"),
    _c("ship", "empty folder", "{empty} --as student", "{empty}", "policy.pt"),
    _c("ship", "corrupt file", "{run} --as teacher", "policy.pt"),
    _c("ship", "unknown name", "{run} --as coach", "--as"),
    # ------------------------------------------------------------------ bgr score-trace
    _c("score-trace", "zero", "--episodes 0", "--episodes"),
    _c("score-trace", "corrupt file", "--policy {garbage}", "{garbage}"),
    _c("score-trace", "zero", "--window 0", "--window"),
    _c("score-trace", "negative", "--plot -1", "--plot"),
    _c("score-trace", "directory for a file", "--out {dir}", "--out", "{dir}"),
    # ------------------------------------------------------------------ bgr distill
    _c("distill", "missing flag", "--out {tmp}/s", "--teacher"),
    _c("distill", "missing file", "--teacher {missing} --out {tmp}/s", "--teacher", "{missing}"),
    _c("distill", "corrupt file", "--teacher {garbage} --out {tmp}/s", "{garbage}", "not a bgr checkpoint ("),
    _c("distill", "directory for a file", "--teacher {dir} --out {tmp}/s", "--teacher", "{dir}"),
    _c("distill", "zero", "--teacher {teacher} --budget 0 --out {tmp}/s", "--budget"),
    _c("distill", "zero", "--teacher {teacher} --num-envs 0 --out {tmp}/s", "--num-envs"),
    _c("distill", "zero", "--teacher {teacher} --batch-size 0 --out {tmp}/s", "--batch-size"),
    _c("distill", "zero", "--teacher {teacher} --buffer-size 0 --out {tmp}/s", "--buffer-size"),
    _c("distill", "zero", "--teacher {teacher} --updates 0 --out {tmp}/s", "--updates"),
    _c("distill", "nan", "--teacher {teacher} --lr nan --out {tmp}/s", "--lr"),
    _c("distill", "negative", "--teacher {teacher} --beta-iterations -1 --out {tmp}/s", "--beta-iterations"),
    _c("distill", "missing file", "--teacher {teacher} --init {missing} --out {tmp}/s", "--init", "{missing}"),
    _c("distill", "existing output", "--teacher {teacher} --out {run}", "{run}", "--resume"),
    _c("distill", "missing file", "--resume {missing}", "--resume", "{missing}"),
    _c("distill", "corrupt file", "--resume {bad_run}", "--resume", "config.json"),
    # ------------------------------------------------------------------ bgr ablate
    _c("ablate", "missing flag", "--blocks controller", "--out"),
    _c("ablate", "existing output", "--out {file}", "--out", "{file}"),
    _c("ablate", "unknown name", "--blocks pca,nosuch --out {tmp}/a", "--blocks", "nosuch"),
    _c("ablate", "zero", "--episodes 0 --out {tmp}/a", "--episodes"),
    _c("ablate", "wrong type", "--train-budget soon --out {tmp}/a", "--train-budget"),
    _c("ablate", "zero", "--distill-budget 0 --out {tmp}/a", "--distill-budget"),
    _c("ablate", "missing file", "--teacher {missing} --out {tmp}/a", "--teacher", "{missing}"),
    _c("ablate", "corrupt file", "--policy {garbage} --blocks controller --out {tmp}/a", "{garbage}"),
    _c("ablate", "existing output", "--train-dir {file} --out {tmp}/a", "--train-dir", "{file}"),
    # ------------------------------------------------------------------ bgr transfer
    _c("transfer", "corrupt file", "--checkpoint {garbage} --engines mujoco", "{garbage}", "not a bgr checkpoint ("),
    _c("transfer", "missing file", "--checkpoint {missing} --engines mujoco", "{missing}"),
    _c("transfer", "unknown name", "--checkpoint student --engines nosuch", "nosuch"),
    _c("transfer", "zero", "--checkpoint student --episodes 0", "--episodes"),
    _c("transfer", "negative", "--checkpoint student --nominal-episodes -1", "--nominal-episodes"),
    _c("transfer", "unknown name", "--checkpoint student --engines mujoco --perturbations gravity", "--perturbations",
       "gravity"),
    _c("transfer", "zero", "--checkpoint student --engines mujoco --window 0", "--window"),
    _c("transfer", "nan", "--checkpoint student --engines mujoco --window nan", "--window"),
    _c("transfer", "missing file", "--checkpoint student --engines mujoco --thresholds {missing}", "{missing}"),
    _c("transfer", "corrupt file", "--checkpoint student --engines mujoco --thresholds {garbage_yaml}",
       "{garbage_yaml}"),
    _c("transfer", "unknown name", "--checkpoint student --engines mujoco --training-engine nosuch", "nosuch"),
    _c("transfer", "existing output", "--checkpoint student --engines mujoco --out {file}", "--out", "{file}"),
    # ------------------------------------------------------------------ bgr analyze-score
    _c("analyze-score", "zero", "--episodes 0", "--episodes"),
    _c("analyze-score", "zero", "--window 0", "--window"),
    _c("analyze-score", "negative", "--before -1", "--before"),
    _c("analyze-score", "nan", "--after nan", "--after"),
    _c("analyze-score", "corrupt file", "--policy {garbage}", "{garbage}"),
    _c("analyze-score", "existing output", "--out {file}", "--out", "{file}"),
    # ------------------------------------------------------------------ bgr objects
    _c("objects import", "missing file", "{missing}", "{missing}"),
    _c("objects import", "file for a folder", "{file}", "{file}"),
    _c("objects import", "empty folder", "{empty}", "{empty}"),
    _c("objects import", "zero", "{mesh_dir} --scale 0", "--scale"),
    _c("objects import", "nan", "{mesh_dir} --scale nan", "--scale"),
    _c("objects import", "negative", "{mesh_dir} --density -1", "--density"),
    _c("objects import", "zero", "{mesh_dir} --threshold 0", "--threshold"),
    _c("objects import", "zero", "{mesh_dir} --max-parts 0", "--max-parts"),
    _c("objects import", "zero", "{mesh_dir} --jobs 0", "--jobs"),
    _c("objects import", "existing output", "{mesh_dir} --out {file}", "--out", "{file}"),
    _c("objects list", "unknown name", "nosuch-set", "nosuch-set"),
    _c("objects list", "missing file", "{missing}", "{missing}"),
    _c("objects list", "negative", "default --limit -1", "--limit"),
    # ------------------------------------------------------------------ bgr deploy, bgr replay
    _c("deploy", "corrupt file", "--checkpoint {garbage}", "{garbage}"),
    _c("deploy", "zero", "--episodes 0", "--episodes"),
    _c("deploy", "missing file", "--certificate {missing}", "{missing}"),
    _c("deploy", "missing flag", "--driver real", "--flexiv-serial"),
    _c("deploy", "missing file", "--robot {missing}", "{missing}"),
    _c("deploy", "existing output", "--out {file}", "--out", "{file}"),
    _c("replay", "missing file", "{missing}", "{missing}"),
    _c("replay", "empty folder", "{empty}", "{empty}"),
    # ------------------------------------------------------------------ bgr synergy, robots, backends
    _c("synergy fit", "missing file", "--postures {missing}", "{missing}"),
    _c("synergy fit", "corrupt file", "--postures {garbage_yaml}", "{garbage_yaml}"),
    _c("synergy fit", "directory for a file", "--postures {dir}", "{dir}"),
    _c("synergy fit", "zero", "--postures {postures} --k 0 --out {tmp}/b.npz", "--k"),
    _c("synergy fit", "out of range", "--postures {postures} --variance 1.5 --out {tmp}/b.npz", "--variance"),
    _c("synergy fit", "nan", "--postures {postures} --variance nan --out {tmp}/b.npz", "--variance"),
    _c("synergy fit", "directory for a file", "--postures {postures} --out {dir}", "--out", "{dir}"),
    _c("synergy plot", "missing file", "--basis {missing}", "{missing}"),
    _c("synergy plot", "corrupt file", "--basis {garbage}", "{garbage}"),
    _c("synergy plot", "existing output", "--out-dir {file}", "--out-dir", "{file}"),
    _c("robots check", "missing file", "{missing}", "{missing}"),
    _c("robots check", "directory for a file", "{dir}", "{dir}"),
    _c("robots check", "corrupt file", "{garbage_yaml}", "{garbage_yaml}"),
    _c("robots check", "unreadable file", "{unreadable}", "{unreadable}", unreadable=True),
    _c("robots home", "missing file", "{missing}", "{missing}"),
    _c("robots home", "directory for a file", "{dir}", "{dir}"),
    _c("robots home", "corrupt file", "{garbage_yaml}", "{garbage_yaml}"),
    _c("robots home", "negative", "--margin -1 {other_robot}", "--margin"),
    _c("robots home", "nan", "--margin nan {other_robot}", "--margin"),
    _c("robots home", "wrong type", "--margin wide {missing}", "--margin"),
    _c("robots home", "zero", "--starts 0 {missing}", "--starts"),
    _c("backends", "unknown argument", "--verbose", "--verbose"),
)


def commands() -> list[str]:
    """Every leaf command of `bgr --help` (sub-commands of `synergy`, `robots`, `objects` spelled out)."""
    import argparse

    from bgr.cli.main import build_parser

    def leaves(parser, prefix):
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            return [prefix]
        return [leaf for name, p in subs[0].choices.items() for leaf in leaves(p, f"{prefix} {name}".strip())]

    return leaves(build_parser(), "")


def materialize(tmp: Path) -> dict[str, str]:
    """Create the files the cases name under `tmp`; returns the placeholder -> path mapping."""
    tmp.mkdir(parents=True, exist_ok=True)
    paths = {"tmp": tmp, "missing": tmp / "no-such-thing", "dir": tmp / "a-folder", "empty": tmp / "empty-folder",
             "file": tmp / "in-the-way.txt", "garbage": tmp / "garbage.pt", "garbage_yaml": tmp / "garbage.yaml",
             "unreadable": tmp / "unreadable.yaml", "run": tmp / "a-run", "bad_run": tmp / "bad-config-run",
             "garbage_checkpoint_run": tmp / "bad-checkpoint-run", "bad_metrics_run": tmp / "bad-metrics-run",
             "mesh_dir": tmp / "meshes", "postures": tmp / "postures.npy", "other_robot": tmp / "robots" / "other.yaml"}
    for name in ("dir", "empty", "run", "bad_run", "garbage_checkpoint_run", "bad_metrics_run", "mesh_dir"):
        paths[name].mkdir(exist_ok=True)
    (paths["dir"] / "something.txt").write_text("a file in a folder\n")
    paths["file"].write_text("in the way\n")
    paths["garbage"].write_bytes(b"\x00\x01 garbage, not a torch file")
    paths["garbage_yaml"].write_text("{ this: is: not [ yaml\n")
    paths["unreadable"].write_text("name: secret\n")
    paths["unreadable"].chmod(0)
    # A run folder as `bgr train` leaves it, but with a policy and checkpoint that are not bgr checkpoints.
    for name in ("checkpoint.pt", "policy.pt"):
        (paths["run"] / name).write_bytes(b"\x00 not a checkpoint")
    (paths["run"] / "metrics.csv").write_text("iteration,frames,episode_success\n1,16,0.0\n2,32,0.5\n")
    (paths["run"] / "config.json").write_text("{}\n")
    (paths["bad_run"] / "config.json").write_text("{ not json\n")
    _train_config(paths["garbage_checkpoint_run"])
    (paths["garbage_checkpoint_run"] / "checkpoint.pt").write_bytes(b"\x00 not a checkpoint")
    (paths["bad_metrics_run"] / "metrics.csv").write_text("iteration,frames\n1,oops\n")
    (paths["mesh_dir"] / "cube.obj").write_text(_CUBE_OBJ)
    import numpy as np

    _postures(paths["postures"])
    _foreign_robot(paths["other_robot"])
    paths["teacher"] = _shipped("teacher.pt")
    return {k: str(v) for k, v in paths.items()}


def _postures(path: Path) -> None:
    """A valid posture set of the default hand: 30 postures uniformly inside its joint limits."""
    import numpy as np

    from bgr.robot.loader import load_robot

    group = load_robot("default").hand.group
    np.save(path, np.random.default_rng(0).uniform(group.lower, group.upper, size=(30, group.dof)))


def _shipped(name: str) -> Path:
    import bgr.policies

    return Path(bgr.policies.__path__[0]) / "bgr-default" / name


def _train_config(folder: Path) -> None:
    """A valid config.json of a tiny `bgr train` run (what --resume rebuilds the run from)."""
    from dataclasses import asdict

    from bgr.io import atomic_write_json
    from bgr.learn.train import TeacherRunConfig, _jsonable

    atomic_write_json(folder / "config.json", _jsonable(asdict(TeacherRunConfig(num_envs=2, budget="16"))))


def _foreign_robot(path: Path) -> None:
    """A robot of another hand (other servo gains): no shipped policy fits it."""
    from importlib.resources import files

    robots = Path(str(files("bgr.robots")))
    path.parent.mkdir(parents=True, exist_ok=True)
    if not (path.parent / "default").exists():
        shutil.copytree(robots / "default", path.parent / "default")
    text = (robots / "default.yaml").read_text().replace("name: bgr-default", "name: other-robot")
    path.write_text(text + "hand: {kp: 4.0}      # overrides the hand part's 3.0\n")


_CUBE_OBJ = """v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1
f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8
"""


class SimulationStarted(BaseException):
    """A backend was built while a bad-input case ran: the mistake was caught too late (or not at all).

    A BaseException, so that the CLI's error boundary (which catches Exception) lets it through."""


@contextlib.contextmanager
def no_simulation():
    """Within: building any physics backend (every world is built by make_backend) or starting a process (the
    runtime of `bgr deploy` simulates in its own processes) raises SimulationStarted."""
    import multiprocessing.process

    import bgr.backends

    original, start = bgr.backends.backend_class, multiprocessing.process.BaseProcess.start

    def no_process(self):
        raise SimulationStarted(f"process {self.name} was started: the bad input was not refused before simulating")

    def guarded(name):
        cls = original(name)

        def refuse(self, *args, **kwargs):
            raise SimulationStarted(f"a {name} backend was built: the bad input was not refused before simulating")

        return type(cls.__name__, (cls,), {"__init__": refuse})

    bgr.backends.backend_class, multiprocessing.process.BaseProcess.start = guarded, no_process
    try:
        yield
    finally:
        bgr.backends.backend_class, multiprocessing.process.BaseProcess.start = original, start


def argv_of(case: Case, paths: dict[str, str]) -> list[str]:
    return [a.format(**paths) for a in case.argv]


def expected_names(case: Case, paths: dict[str, str]) -> list[str]:
    return [n.format(**paths) for n in case.names]


def verdict(case: Case, paths: dict[str, str], status: int | None, err: str) -> str | None:
    """None when the case behaved (exit 2, no traceback, every name in the message, refused before any
    simulation: status None), else what went wrong."""
    if status is None:
        return f"not refused before simulating:\n{err}"
    if "Traceback" in err:
        return f"a traceback (exit {status}):\n{err}"
    if status != 2:
        return f"exit {status}, expected 2:\n{err}"
    missing = [n for n in expected_names(case, paths) if n not in err]
    if missing:
        return f"the message does not name {missing}:\n{err}"
    return None


def run_in_process(case: Case, paths: dict[str, str]) -> tuple[int | None, str, float]:
    """(exit status, stdout + stderr, seconds) of the case through bgr.cli.main; status None when it built a
    backend (SimulationStarted)."""
    from bgr.cli import main

    out, err = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with no_simulation(), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = main(argv_of(case, paths))
        except SimulationStarted as started:
            status = None
            print(f"{SimulationStarted.__name__}: {started}", file=sys.stderr)
    return status, out.getvalue() + err.getvalue(), time.perf_counter() - t0


def running_as_root() -> bool:
    return hasattr(os, "geteuid") and os.geteuid() == 0


def table(results: list[tuple[Case, str | None, float]]) -> str:
    """The markdown table of docs/reliability.md: cases per command, by outcome."""
    rows: dict[str, dict] = {}
    for case, problem, seconds in results:
        r = rows.setdefault(case.command, {"cases": 0, "named": 0, "tracebacks": 0, "other": 0, "edges": [],
                                           "slowest": 0.0})
        r["cases"] += 1
        r["slowest"] = max(r["slowest"], seconds)
        if problem is None:
            r["named"] += 1
        elif problem.startswith("a traceback"):
            r["tracebacks"] += 1
        else:
            r["other"] += 1
        if case.edge not in r["edges"]:
            r["edges"].append(case.edge)
    lines = ["| command | bad inputs tried | kinds of mistake | named errors (exit 2) | tracebacks | other "
             "failures | hangs | slowest |", "|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        lines.append(f"| `bgr {name}` | {r['cases']} | {', '.join(r['edges'])} | {r['named']} | {r['tracebacks']} | "
                     f"{r['other']} | 0 | {r['slowest']:.1f} s |")
    total = sum(r["cases"] for r in rows.values())
    lines.append(f"| **all {len(rows)} commands** | **{total}** | | **{sum(r['named'] for r in rows.values())}** | "
                 f"**{sum(r['tracebacks'] for r in rows.values())}** | **{sum(r['other'] for r in rows.values())}** "
                 "| **0** | |")
    return "\n".join(lines)


def main() -> int:
    """Run every case in this process and print the table (and each failure)."""
    import tempfile

    results = []
    with tempfile.TemporaryDirectory() as tmp:
        paths = materialize(Path(tmp))
        os.chdir(tmp)                       # a default output folder (runs/...) lands there, not in the checkout
        for case in CASES:
            if case.needs_unreadable and running_as_root():
                print(f"skipped (running as root, chmod 000 blocks no read): {case.id}", file=sys.stderr)
                continue
            status, text, seconds = run_in_process(case, paths)
            problem = verdict(case, paths, status, text)
            if problem:
                print(f"FAIL {case.id}: {problem}", file=sys.stderr)
            results.append((case, problem, seconds))
    print(table(results))
    untested = sorted(set(commands()) - {c.command for c in CASES})
    if untested:
        print(f"commands without a case: {', '.join(untested)}", file=sys.stderr)
    return 0 if all(p is None for _, p, _ in results) and not untested else 1


if __name__ == "__main__":
    sys.exit(main())
