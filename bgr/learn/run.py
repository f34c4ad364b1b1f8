"""Run folders: resolved config, CSV and TensorBoard logs, a progress line with ETA, checkpoints.

Layout of a run folder:
  config.json       the resolved configuration (what `--resume` rebuilds the run from)
  metrics.csv       one row per iteration (union of all metric names; blanks where absent)
  tb/               TensorBoard event files
  objects.csv       training success per object and scale (all episodes and the recent ones), hardest first
  checkpoint.pt     the latest exact-resume checkpoint (written atomically)
  policy.pt         the trained policy alone (what `bgr eval --checkpoint` loads)
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from bgr.errors import FileFormatError, MissingFileError, UsageError
from bgr.io import atomic_write_json, atomic_write_text, remove_temporaries
from bgr.learn.checkpoint import load_checkpoint, save_checkpoint
from bgr.learn.remote import RayRollout


COLLECTORS = ("local", "ray")


@dataclass(frozen=True)
class RunSetup:
    """What every training run names: engine, robot, objects, batch, seed, threads, budget, checkpoint period."""

    backend: str = "mujoco"
    robot: str = "default"
    asset_dir: str | None = None
    objects: str = "default"
    num_envs: int = 64
    seed: int = 0
    threads: int = 0                   # physics threads (0: all cores)
    torch_threads: int = 0             # learner threads (0: torch's default)
    budget: str = "2h"
    checkpoint_minutes: float = 5.0
    # Mixed-engine run (`--mix-backends`): engines whose worlds join `backend`'s in every iteration, the
    # `num_envs` worlds split evenly among them all; () for one engine (as every run before the field existed).
    mix_backends: tuple[str, ...] = ()
    # Collection (`--collector`): "local" steps every world in this process; "ray" on `workers` Ray workers,
    # `num_envs` split evenly among them (bgr.learn.remote). Runs from before the fields existed were local.
    collector: str = "local"
    workers: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "mix_backends", tuple(self.mix_backends))    # config.json holds a list
        if self.collector not in COLLECTORS:
            raise UsageError(f"--collector: expected one of {', '.join(COLLECTORS)}, got {self.collector!r}")
        if int(self.workers) < 1 or (self.collector == "local" and self.workers != 1):
            raise UsageError(f"--workers {self.workers}: expected a positive number of Ray workers, with "
                             "--collector ray (a local run has one)")
        if self.collector == "ray" and self.mix_backends:
            raise UsageError("--collector ray: a mixed-engine run (--mix-backends) collects in this process only")
        if self.collector == "ray" and self.num_envs % self.workers:
            raise UsageError(f"--num-envs {self.num_envs}: must split evenly over --workers {self.workers}")
        engines = self.engines
        if len(set(engines)) != len(engines):
            raise UsageError(f"--mix-backends: {', '.join(self.mix_backends)} repeats an engine of the run "
                             f"(--backend {self.backend}); name each engine once")
        if self.mix_backends and self.num_envs < 2 * len(engines):
            raise UsageError(f"--num-envs {self.num_envs}: a run on {len(engines)} engines needs at least "
                             f"{2 * len(engines)} worlds (two per engine)")

    @property
    def engines(self) -> tuple[str, ...]:
        """Every engine of the run, the primary one (`backend`) first."""
        return (self.backend, *self.mix_backends)

    def worlds_per_engine(self) -> list[int]:
        """`num_envs` split as evenly as possible over `engines` (the first ones take the remainder)."""
        k = len(self.engines)
        return [self.num_envs // k + (i < self.num_envs % k) for i in range(k)]

    def engines_text(self) -> str:
        """The run's engine, or its engines and their worlds in a mixed-engine run."""
        if not self.mix_backends:
            return self.backend
        return "mixed " + " + ".join(f"{e} ({n} worlds)" for e, n in zip(self.engines, self.worlds_per_engine()))


def ray_collector(cfg: RunSetup, make, address: str = "local"):
    """The collector factory of a `--collector ray` run (PPOTrainer's and DAggerTrainer's `collector`):
    `workers` RayRollout workers of num_envs / workers worlds each, made by make(engine, worlds, seed)
    on the workers, with `threads` physics threads each (0: one)."""
    worlds = cfg.num_envs // cfg.workers
    engine, threads = cfg.backend, max(1, cfg.threads)
    return lambda env, policy, steps, exploration: RayRollout(
        env, policy, steps, exploration, make_env=lambda k, seed: make(engine, worlds, seed, threads),
        workers=cfg.workers, worlds=worlds, seed=cfg.seed, address=address, threads=threads)


def learner_envs(cfg: RunSetup, make) -> list:
    """The envs a trainer is built on: every engine's worlds (`build_envs`), or with `--collector ray` one
    worker's worlds, never stepped (the learner's specs; the workers step their own)."""
    if cfg.collector == "local":
        return build_envs(cfg, lambda engine, n, seed: make(engine, n, seed, cfg.threads))
    env = make(cfg.backend, cfg.num_envs // cfg.workers, cfg.seed, 1)
    env.set_seed(cfg.seed)
    return [env]


def build_envs(cfg: RunSetup, make) -> list:
    """One env per engine of `cfg`: make(engine, num_envs, seed) with world seeds seed, seed + 1, ...

    The envs already built are closed if a later one fails.
    """
    envs = []
    try:
        for i, (engine, n) in enumerate(zip(cfg.engines, cfg.worlds_per_engine())):
            env = make(engine, n, cfg.seed + i)
            env.set_seed(cfg.seed + i)
            envs.append(env)
    except BaseException:
        for env in envs:
            env.close()
        raise
    return envs


def tuples(d: dict) -> dict:
    """JSON lists back to the tuples of a frozen config dataclass (one level): config.json -> Config(**d)."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}


def parse_budget(text: str) -> tuple[int | None, float | None]:
    """'3h', '45m', '90s' -> (None, seconds); '5M', '2.5e6', '200k' env frames -> (frames, None)."""
    t = str(text).strip()
    units = {"h": 3600.0, "m": 60.0, "s": 1.0}
    mult = {"k": 1e3, "M": 1e6, "G": 1e9}
    try:
        if t and t[-1] in units:
            value = float(t[:-1]) * units[t[-1]]
            if value > 0:
                return None, value
        else:
            value = float(t[:-1]) * mult[t[-1]] if t and t[-1] in mult else float(t)
            if value >= 1:
                return int(value), None
    except ValueError:
        pass
    raise UsageError(f"--budget: expected a time ('3h', '45m', '90s') or a number of env frames ('5M', '200k', "
                     f"'2.5e6'), got {text!r}")


class MetricsLog:
    """Per-iteration metrics to metrics.csv (rewritten atomically) and TensorBoard, keyed by iteration."""

    def __init__(self, folder: Path, resume_iteration: int | None = None):
        self.path = folder / "metrics.csv"
        self.rows: list[dict] = []
        if resume_iteration is not None and self.path.is_file():
            with open(self.path, newline="") as f:
                self.rows = [r for r in csv.DictReader(f) if int(r["iteration"]) <= resume_iteration]
        from torch.utils.tensorboard import SummaryWriter

        # purge_step drops events logged after the checkpoint, so a resumed curve continues where it stopped.
        self.tb = SummaryWriter(str(folder / "tb"), purge_step=None if resume_iteration is None else resume_iteration + 1)

    def log(self, iteration: int, metrics: dict[str, float]) -> None:
        row = {"iteration": iteration, **metrics}
        self.rows.append(row)
        for k, v in metrics.items():
            if isinstance(v, (int, float)) and math.isfinite(v):
                self.tb.add_scalar(k, v, iteration)

    def flush(self) -> None:
        names: list[str] = []
        for r in self.rows:
            names += [k for k in r if k not in names]
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=names)
        w.writeheader()
        w.writerows(self.rows)
        atomic_write_text(self.path, buf.getvalue())
        self.tb.flush()

    def close(self) -> None:
        self.flush()
        self.tb.close()


class Progress:
    """A one-line progress report with an ETA against a frame or time budget."""

    def __init__(self, frames_budget: int | None, seconds_budget: float | None, stream=None):
        self.frames_budget, self.seconds_budget = frames_budget, seconds_budget
        self.stream = sys.stderr if stream is None else stream     # the stderr of now (redirections included)

    def fraction(self, frames: int, seconds: float) -> float:
        if self.frames_budget:
            return min(1.0, frames / self.frames_budget)
        return min(1.0, seconds / self.seconds_budget) if self.seconds_budget else 0.0

    def done(self, frames: int, seconds: float) -> bool:
        return self.fraction(frames, seconds) >= 1.0

    def line(self, iteration: int, frames: int, seconds: float, session_frames: int, session_s: float,
             metrics: dict[str, float]) -> str:
        frac = self.fraction(frames, seconds)
        rate = session_frames / max(session_s, 1e-9)
        if self.frames_budget:
            eta = max(0.0, self.frames_budget - frames) / max(rate, 1e-9)
        else:
            eta = max(0.0, (self.seconds_budget or 0.0) - seconds)
        parts = [f"iter {iteration}", f"{frames / 1e6:.2f}M frames", f"{100 * frac:4.1f}%",
                 f"{rate:.0f} frames/s", f"elapsed {_hms(seconds)}", f"ETA {_hms(eta)}"]
        for key, label in (("episode_success", "success"), ("episode_lifted", "lifted"), ("episode_return", "return"),
                           ("loss", "loss"), ("eval_success", "eval success")):
            if key in metrics:
                parts.append(f"{label} {metrics[key]:.3f}")
        return " | ".join(parts)

    def print(self, text: str) -> None:
        print(text, file=self.stream, flush=True)


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def write_object_rows(path: Path, rows: list[dict]) -> Path:
    """RUN/objects.csv: one row per (object, scale) of the training success, written atomically."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=["object", "scale", "episodes", "success", "recent_success"])
    w.writeheader()
    w.writerows({**r, "success": f"{r['success']:.3f}", "recent_success": f"{r['recent_success']:.3f}"} for r in rows)
    return atomic_write_text(path, buf.getvalue())


def write_config(folder: Path, config: dict) -> Path:
    return atomic_write_json(folder / "config.json", config)


def extend_budget(folder: Path, budget: str) -> None:
    """Make `budget` the new total of the run in `folder` (`--resume --budget`; config.json rewritten)."""
    parse_budget(budget)
    write_config(folder, {**read_config(folder), "budget": budget})


def read_config(folder: Path) -> dict:
    """RUN/config.json as a dict; a MissingFileError or FileFormatError naming the folder when it is not one."""
    path = Path(folder) / "config.json"
    if not path.is_file():
        raise MissingFileError(f"--resume {folder}: no config.json there (not a bgr run folder)")
    try:
        config = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise FileFormatError(f"--resume {folder}: config.json is not valid JSON ({err}); not a bgr run folder, "
                              "or a damaged one") from None
    if not isinstance(config, dict):
        raise FileFormatError(f"--resume {folder}: config.json does not hold a run configuration")
    return config


def config_from(folder: Path, from_dict):
    """The run config `from_dict(RUN/config.json)`; a FileFormatError naming the folder when fields are wrong."""
    config = read_config(folder)
    try:
        return from_dict(config)
    except (KeyError, TypeError, ValueError) as err:     # a missing, unknown or out-of-range field
        raise FileFormatError(f"--resume {folder}: config.json is not a configuration of this kind of run "
                              f"({type(err).__name__}: {err})") from None


def check_resumable(folder: Path, run_kind: str) -> None:
    """Refuse, before any world is built, a run folder whose checkpoint.pt is not a `run_kind` checkpoint."""
    if (Path(folder) / "checkpoint.pt").is_file():
        load_checkpoint(Path(folder) / "checkpoint.pt", kind=run_kind)


class Stopwatch:
    """Wall-clock of a run across sessions: seconds so far = stored + this session's."""

    def __init__(self, stored: float = 0.0):
        self.stored, self.t0 = float(stored), time.perf_counter()

    def session(self) -> float:
        return time.perf_counter() - self.t0

    def total(self) -> float:
        return self.stored + self.session()


def run_until_budget(folder: Path, trainer, *, run_kind: str, policy_kind: str, policy_payload, budget: str,
                     checkpoint_minutes: float, resume: bool, header: str, suffix=None, log_every: int = 1) -> None:
    """The loop shared by `bgr train` and `bgr distill`: iterate until the budget is spent, log every
    iteration, checkpoint every `checkpoint_minutes` and at the end (RUN/checkpoint.pt for exact resume,
    RUN/policy.pt for inference).

    trainer: has iteration() -> metrics, state_dict(), load_state_dict(), object_rows(), iterations, frames,
    base_env (the primary env), envs (every engine's) and close().
    policy_payload: () -> dict written as the `policy_kind` checkpoint. suffix: metrics -> extra progress text.
    """

    frames_budget, seconds_budget = parse_budget(budget)
    robot = trainer.base_env.robot
    stored_s = 0.0
    if resume:      # a run killed while writing left its half-written temporaries (never read) behind
        remove_temporaries(folder, ("checkpoint.pt", "policy.pt", "objects.csv", "metrics.csv", "config.json"))
    if resume and (folder / "checkpoint.pt").is_file():
        state = load_checkpoint(folder / "checkpoint.pt", kind=run_kind, robot=robot)
        trainer.load_state_dict(state["trainer"])
        stored_s = float(state["wall_s"])
    log = MetricsLog(folder, resume_iteration=trainer.iterations if resume else None)
    clock, progress = Stopwatch(stored_s), Progress(frames_budget, seconds_budget)
    frames0, last_ckpt = trainer.frames, time.perf_counter()
    resumed = f", resumed at iteration {trainer.iterations}" if stored_s else ""
    unsaved = [env.backend.name for env in trainer.envs if not env.supports_state]
    if resumed and unsaved:
        which = f"{' and '.join(unsaved)} backends cannot save their" if len(unsaved) > 1 else \
            f"{unsaved[0]} backend cannot save its"
        resumed += f" with fresh episodes (the {which} worlds: the resume is not bit-exact)"
    progress.print(header + resumed)

    def checkpoint() -> None:
        # checkpoint.pt last: it is the commit point of a resume. Killed before it, the run resumes from the
        # previous one (metrics.csv rows after it are dropped, policy.pt and objects.csv rewritten).
        log.flush()
        write_object_rows(folder / "objects.csv", trainer.object_rows())
        save_checkpoint(folder / "policy.pt", policy_payload(), kind=policy_kind, robot=robot)
        save_checkpoint(folder / "checkpoint.pt", {"trainer": trainer.state_dict(), "wall_s": clock.total()},
                        kind=run_kind, robot=robot)

    try:
        while not progress.done(trainer.frames, clock.total()):
            metrics = trainer.iteration()
            metrics.update(frames=trainer.frames, wall_s=clock.total())
            log.log(trainer.iterations, metrics)
            if trainer.iterations % log_every == 0:
                line = progress.line(trainer.iterations, trainer.frames, clock.total(), trainer.frames - frames0,
                                     clock.session(), metrics)
                progress.print(line + (suffix(metrics) if suffix else ""))
            if time.perf_counter() - last_ckpt > 60 * checkpoint_minutes:
                checkpoint()
                last_ckpt = time.perf_counter()
        checkpoint()
    finally:
        log.close()
        trainer.close()
