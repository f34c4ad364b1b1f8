"""`bgr distill`: DAgger distillation of a trained teacher into the blind student, as a resumable run.

Same run-folder conventions as `bgr train` (bgr.learn.run): config.json, metrics.csv, tb/,
checkpoint.pt (kind "student-run", exact resume) and policy.pt (kind "student": the StudentNet
weights, its sizes, its observation mode and the sha256 of the teacher file it was distilled from).
"""

from __future__ import annotations

import platform
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from bgr.envs.grasp_lift import GraspLiftEnv
from bgr.errors import MissingFileError, OutputConflict, UsageError
from bgr.learn.checkpoint import CheckpointError, file_sha256
from bgr.learn.dagger import DAggerConfig, DAggerTrainer
from bgr.learn.policies import load_student, load_teacher, shipped_policy_path
from bgr.control.synergy import synergy_state
from bgr.learn.run import (RunSetup, check_resumable, config_from, extend_budget, parse_budget,
                           learner_envs, ray_collector, run_until_budget, tuples, write_config)
from bgr.objects.library import object_mixture
from bgr.robot.loader import load_robot
from bgr.tasks.grasp_lift import STUDENT_OBS, GraspLiftConfig, Randomization, parse_spawn, with_workspace


@dataclass(frozen=True)
class StudentRunConfig(RunSetup):
    """What a distillation run is: the teacher file, engine, robot, objects, batch, seed, budget, DAgger settings."""

    teacher: str = ""                  # teacher policy file (RUN/policy.pt of `bgr train`), absolute
    teacher_sha256: str = ""           # its hash when the run started (checked again at resume)
    budget: str = "1h"
    dagger: DAggerConfig = field(default_factory=DAggerConfig)
    # Student observation (Table III): "q_cmd" (q, q - q_cmd), "q_tgt" (q, q - q_tgt) or "q" (q alone).
    # Runs from before the field existed were "q_cmd", the default.
    student_obs: str = "q_cmd"
    # Domain randomisation of the DAgger rollouts (`--randomize`); runs from before the field existed
    # used the defaults.
    randomization: Randomization = field(default_factory=Randomization)
    # Warm start (`--init`): the student file whose weights the run starts from, absolute, and its hash;
    # "" for a student from scratch (as every run before the field existed).
    init: str = ""
    init_sha256: str = ""
    # Object spawn box XMIN,XMAX,YMIN,YMAX of the DAgger rollouts (`--spawn`); "" the task's default box.
    spawn: str = ""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.spawn:
            parse_spawn(self.spawn)
        if self.student_obs not in STUDENT_OBS:
            raise UsageError(f"--student-obs: expected one of {', '.join(STUDENT_OBS)}, got {self.student_obs!r}")

    @classmethod
    def from_dict(cls, d: dict) -> StudentRunConfig:
        fields = {k: v for k, v in d.items() if not k.startswith("_")}   # "_host": provenance only
        fields["dagger"] = DAggerConfig(**tuples(d["dagger"]))
        if "randomization" in d:
            fields["randomization"] = Randomization(**tuples(d["randomization"]))
        return cls(**fields)


def distill_task(cfg: StudentRunConfig, robot, teacher) -> GraspLiftConfig:
    """The DAgger rollouts' task: the teacher's action space, the robot YAML's `workspace:` box, `--spawn` over it."""
    task = with_workspace(GraspLiftConfig(randomization=cfg.randomization), robot.workspace)
    task = replace(teacher.task_config(task), student_obs=cfg.student_obs)
    if cfg.spawn:
        spawn_x, spawn_y = parse_spawn(cfg.spawn)
        task = replace(task, spawn_x=spawn_x, spawn_y=spawn_y)
    return task


def build_distiller(cfg: StudentRunConfig, ray_address: str = "local") -> DAggerTrainer:
    """Seeded env, loaded teacher (refused if made for another robot) and DAgger trainer of a run configuration
    (`ray_address`: the cluster of a `--collector ray` run)."""
    if not cfg.teacher:
        raise UsageError("--teacher: the teacher policy file (RUN/policy.pt of `bgr train`) is required")
    torch.manual_seed(cfg.seed)
    if cfg.torch_threads:
        torch.set_num_threads(cfg.torch_threads)
    robot = load_robot(cfg.robot, asset_dir=cfg.asset_dir)
    teacher = load_teacher(cfg.teacher, robot)
    task = distill_task(cfg, robot, teacher)
    objects = object_mixture(cfg.objects, training=True)
    def make(engine, n, seed, threads):
        return GraspLiftEnv(engine, robot, objects, num_envs=n, arm="training", seed=seed, num_threads=threads,
                            synergy=teacher.synergy, config=task)

    envs = learner_envs(cfg, make)
    collector = ray_collector(cfg, make, ray_address) if cfg.collector == "ray" else None
    try:
        return DAggerTrainer(envs[0] if len(envs) == 1 else envs, teacher, cfg.dagger, seed=cfg.seed,
                             collector=collector)
    except BaseException:
        for env in envs:
            env.close()
        raise


def warm_start(trainer: DAggerTrainer, init: str | Path) -> None:
    """Start the student from the weights of `init`, a student of the same robot, action space and observation."""
    env = trainer.base_env
    start = load_student(init, env.robot)
    where = f"--init {init}"
    if start.student_obs != env.cfg.student_obs:
        raise ValueError(f"{where}: a student of observation {start.student_obs!r}, this run distils "
                         f"{env.cfg.student_obs!r} (pass --student-obs {start.student_obs})")
    if start.beta != env.cfg.beta or not _same_basis(start.synergy, env.synergy):
        raise ValueError(f"{where}: its action space (beta {start.beta:g} and its synergy basis) is not the teacher's "
                         f"(beta {env.cfg.beta:g}); a student can only start from one of the same action space")
    try:
        trainer.student.load_state_dict(start.net.state_dict())
    except RuntimeError as exc:
        raise ValueError(f"{where}: its network does not fit this run's student (cells {list(trainer.config.cells)}, "
                         f"{start.obs_dim}-D observations there): {exc}") from None


def _same_basis(a, b) -> bool:
    """Whether two synergy priors (SynergyBasis or None) are the same basis."""
    sa, sb = synergy_state(a), synergy_state(b)
    if sa is None or sb is None:
        return sa is sb
    return all(np.array_equal(sa[k], sb[k]) for k in sa)


def student_policy_payload(trainer: DAggerTrainer, cfg: StudentRunConfig) -> dict:
    """What inference needs: student weights and sizes, the teacher's hash, and the run it came from."""
    s = trainer.student
    return {"student": s.state_dict(), "obs_dim": int(s.normalize.offset.shape[0]),
            "action_dim": int(trainer.base_env.action_spec.shape[-1]), "cells": list(cfg.dagger.cells),
            "synergy": synergy_state(trainer.base_env.synergy), "beta": trainer.base_env.cfg.beta,
            "student_obs": trainer.base_env.cfg.student_obs,
            "teacher": cfg.teacher, "teacher_sha256": cfg.teacher_sha256, "frames": trainer.frames,
            "iterations": trainer.iterations, "run_config": asdict(cfg)}


def distill_student(cfg: StudentRunConfig | None, out: Path | None = None, resume: Path | None = None,
                    budget: str | None = None, log_every: int = 1, ray_address: str = "local") -> Path:
    """Run (or resume) DAgger until the budget is spent; returns the run folder.

    Resuming rebuilds the run from RUN/config.json; `budget` then replaces the stored budget (to extend a run).
    """
    if resume is not None:
        folder = Path(resume)
        cfg = config_from(folder, StudentRunConfig.from_dict)
        check_resumable(folder, "student-run")
        if not Path(cfg.teacher).is_file():
            raise MissingFileError(f"--resume {folder}: the run's teacher {cfg.teacher} is gone")
        if file_sha256(cfg.teacher) != cfg.teacher_sha256:
            raise CheckpointError(f"--resume {folder}: the teacher file {cfg.teacher} changed since the run started "
                                  f"(sha256 {cfg.teacher_sha256[:12]} then, {file_sha256(cfg.teacher)[:12]} now)")
        if budget is not None:
            extend_budget(folder, budget)
            cfg = replace(cfg, budget=budget)
    else:
        if cfg is None or not cfg.teacher:
            raise ValueError("bgr distill: --teacher PATH (a RUN/policy.pt of `bgr train`) or --resume RUN is required")
        if not Path(cfg.teacher).is_file():
            raise MissingFileError(f"--teacher {cfg.teacher}: no such file")
        cfg = replace(cfg, teacher=str(Path(cfg.teacher).resolve()), teacher_sha256=file_sha256(cfg.teacher))
        if cfg.init:
            init = _init_path(cfg.init, cfg)
            cfg = replace(cfg, init=str(init), init_sha256=file_sha256(init))
        folder = Path(out) if out is not None else Path("runs") / time.strftime("student-%Y%m%d-%H%M%S")
        if (folder / "checkpoint.pt").exists():
            raise OutputConflict(f"--out {folder} already holds a run; pass --resume {folder} to continue it")
    parse_budget(cfg.budget)
    trainer = build_distiller(cfg, ray_address)     # fails here, before any folder is written, on a wrong teacher
    if resume is None and cfg.init:
        warm_start(trainer, cfg.init)       # (a resumed run takes its weights from its checkpoint)
    if resume is None:
        folder.mkdir(parents=True, exist_ok=True)
        write_config(folder, {**asdict(cfg), "_host": {"platform": platform.platform(), "torch": torch.__version__}})
    run_until_budget(folder, trainer, run_kind="student-run", policy_kind="student",
                     policy_payload=lambda: student_policy_payload(trainer, cfg), budget=cfg.budget,
                     checkpoint_minutes=cfg.checkpoint_minutes, resume=resume is not None, log_every=log_every,
                     header=f"student run {folder}: {cfg.engines_text()}, robot {trainer.base_env.robot.name}, "
                            f"{cfg.num_envs} worlds, teacher {cfg.teacher} ({cfg.teacher_sha256[:12]}), "
                            f"student observation {cfg.student_obs}, budget {cfg.budget}",
                     suffix=lambda m: (f" | beta {m['beta']:.2f} | train mse {m['train_mse']:.4f}"
                                       f" | held-out mse {m['holdout_mse']:.4f}"))
    return folder


def _init_path(init: str, cfg: StudentRunConfig) -> Path:
    """`--init`'s file: "student" is the robot's shipped student, anything else a RUN/policy.pt of `bgr distill`."""
    path = shipped_policy_path("student", load_robot(cfg.robot, asset_dir=cfg.asset_dir)) if init == "student" \
        else Path(init)
    if not path.is_file():
        raise MissingFileError(f"--init {init}: no such file (expected 'student' or a RUN/policy.pt of `bgr distill`)")
    return path.resolve()
