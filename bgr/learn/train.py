"""`bgr train`: the teacher's PPO run, with a run folder, logs, checkpoints and exact resume."""

from __future__ import annotations

import dataclasses
import platform
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from bgr.envs.grasp_lift import GraspLiftEnv
from bgr.errors import MissingFileError, OutputConflict, UsageError
from bgr.learn.models import NetworkConfig
from bgr.learn.checkpoint import file_sha256, load_checkpoint
from bgr.control.synergy import synergy_from_state, synergy_state
from bgr.learn.policies import shipped_policy_path
from bgr.learn.ppo import PPOConfig, PPOTrainer
from bgr.learn.run import (RunSetup, check_resumable, config_from, extend_budget, parse_budget,
                           learner_envs, ray_collector, read_config, run_until_budget, tuples, write_config)
from bgr.objects.library import object_mixture
from bgr.robot.loader import load_robot
from bgr.tasks.grasp_lift import GraspLiftConfig, Randomization


@dataclass(frozen=True)
class TeacherRunConfig(RunSetup):
    """What a teacher run is: the run setup, PPO settings and the task."""

    ppo: PPOConfig = field(default_factory=PPOConfig)
    task: GraspLiftConfig = field(default_factory=GraspLiftConfig)
    # Warm start (`--init RUN|POLICY`): the teacher run folder (actor and critic) or teacher policy file
    # (actor) the run starts from, absolute, and its file's hash; "" from scratch (as every run before
    # the field existed).
    init: str = ""
    init_sha256: str = ""

    @classmethod
    def from_dict(cls, d: dict) -> "TeacherRunConfig":
        ppo = dict(d["ppo"])
        ppo["network"] = NetworkConfig(**tuples(ppo["network"]))
        task = tuples(d["task"])
        task["randomization"] = Randomization(**tuples(task["randomization"]))
        fields = {k: v for k, v in d.items() if not k.startswith("_")}   # "_host": provenance only
        return cls(**{**fields, "ppo": PPOConfig(**ppo), "task": GraspLiftConfig(**task)})


def build_trainer(cfg: TeacherRunConfig, ray_address: str = "local") -> PPOTrainer:
    """Seeded env and trainer of a run configuration (`ray_address`: the cluster of a `--collector ray` run)."""
    torch.manual_seed(cfg.seed)
    if cfg.torch_threads:
        torch.set_num_threads(cfg.torch_threads)
    robot = load_robot(cfg.robot, asset_dir=cfg.asset_dir)
    objects = object_mixture(cfg.objects, training=True)

    def make(engine, n, seed, threads):
        return GraspLiftEnv(engine, robot, objects, num_envs=n, config=cfg.task, arm="training", seed=seed,
                            num_threads=threads)

    envs = learner_envs(cfg, make)
    collector = ray_collector(cfg, make, ray_address) if cfg.collector == "ray" else None
    return PPOTrainer(envs[0] if len(envs) == 1 else envs, cfg.ppo, collector=collector)


def warm_start(trainer: PPOTrainer, cfg: TeacherRunConfig) -> None:
    """Start the run from `cfg.init`: a teacher run folder (actor, critic and synergy basis of its checkpoint)
    or a teacher policy file such as a shipped teacher.pt (actor and basis; the critic starts afresh, so
    give the run `critic_warmup_iterations`).

    The source must be of the same network and beta (and hand, or robot for a run): refused otherwise
    (the optimiser starts afresh).
    """
    where, init = f"--init {cfg.init}", Path(cfg.init)
    if init.is_file():
        payload = load_checkpoint(init, kind="teacher", robot=trainer.base_env.robot)
        beta, network = float(payload["beta"]), NetworkConfig(**tuples(payload["network"]))
    else:
        theirs = TeacherRunConfig.from_dict(read_config(init))
        beta, network = theirs.task.beta, theirs.ppo.network
    if beta != cfg.task.beta or network != cfg.ppo.network:
        raise UsageError(f"{where}: a teacher of beta {beta:g} and network {asdict(network)}; "
                         f"this run trains beta {cfg.task.beta:g} and {asdict(cfg.ppo.network)}")
    if init.is_file():
        trainer.actor.load_state_dict(payload["actor"])
        synergy = payload["synergy"]
    else:
        state = load_checkpoint(init / "checkpoint.pt", kind="teacher-run", robot=trainer.base_env.robot)
        trainer.actor.load_state_dict(state["trainer"]["actor"])
        trainer.critic.load_state_dict(state["trainer"]["critic"])
        synergy = state["trainer"]["synergy"]
    for env in trainer.envs:
        env.synergy = synergy_from_state(synergy)


def teacher_policy_payload(trainer: PPOTrainer, cfg: TeacherRunConfig) -> dict:
    """What inference needs: actor weights, network sizes and dims, and the run it came from."""
    env = trainer.base_env
    return {"actor": trainer.actor.state_dict(), "network": asdict(cfg.ppo.network),
            "synergy": synergy_state(env.synergy), "beta": env.cfg.beta,
            "obs_dim": env.observation_spec["observation"].shape[-1],
            "critic_dim": env.observation_spec["critic_observation"].shape[-1],
            "action_dim": env.action_spec.shape[-1], "frames": trainer.frames, "iterations": trainer.iterations,
            "run_config": asdict(cfg)}


def train_teacher(cfg: TeacherRunConfig | None, out: Path | None = None, resume: Path | None = None,
                  budget: str | None = None, log_every: int = 1, ray_address: str = "local") -> Path:
    """Run (or resume) PPO until the budget is spent; returns the run folder.

    Resuming rebuilds the run from RUN/config.json; `budget` then replaces the stored budget (to extend a run).
    ray_address: the Ray cluster of a `--collector ray` run (not stored: a resume may run on another).
    """
    if resume is not None:
        folder = Path(resume)
        cfg = config_from(folder, TeacherRunConfig.from_dict)
        check_resumable(folder, "teacher-run")
        if budget is not None:
            extend_budget(folder, budget)
            cfg = dataclasses.replace(cfg, budget=budget)
    else:
        folder = Path(out) if out is not None else Path("runs") / time.strftime("teacher-%Y%m%d-%H%M%S")
        if (folder / "checkpoint.pt").exists():
            raise OutputConflict(f"--out {folder} already holds a run; pass --resume {folder} to continue it")
        parse_budget(cfg.budget)
        if cfg.init:
            init = (shipped_policy_path("teacher", load_robot(cfg.robot, asset_dir=cfg.asset_dir))
                    if cfg.init == "teacher" else Path(cfg.init).resolve())
            if not init.is_file():
                missing = [name for name in ("checkpoint.pt", "config.json") if not (init / name).is_file()]
                if missing:
                    raise MissingFileError(f"--init {cfg.init}: no {' or '.join(missing)} there (expected a "
                                            "`bgr train` run folder or a teacher policy file)")
            source = init if init.is_file() else init / "checkpoint.pt"
            load_checkpoint(source, kind="teacher" if init.is_file() else "teacher-run")   # refused before any world
            cfg = dataclasses.replace(cfg, init=str(init), init_sha256=file_sha256(source))
    trainer = build_trainer(cfg, ray_address)
    if resume is None:
        try:
            if cfg.init:
                warm_start(trainer, cfg)    # (a resumed run takes its weights from its own checkpoint)
        except BaseException:
            trainer.close()
            raise
        folder.mkdir(parents=True, exist_ok=True)
        write_config(folder, _jsonable({**asdict(cfg), "_host": {"platform": platform.platform(),
                                                                  "torch": torch.__version__}}))
    run_until_budget(folder, trainer, run_kind="teacher-run", policy_kind="teacher",
                     policy_payload=lambda: teacher_policy_payload(trainer, cfg), budget=cfg.budget,
                     checkpoint_minutes=cfg.checkpoint_minutes, resume=resume is not None, log_every=log_every,
                     header=f"teacher run {folder}: {cfg.engines_text()}, robot {trainer.base_env.robot.name}, "
                            f"{cfg.num_envs} worlds, budget {cfg.budget}")
    return folder


def _jsonable(x):
    """Tuples and numpy scalars of a config dict as JSON types (the task config written beside the run)."""
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x.item() if hasattr(x, "item") else x


def check_beta(beta: float) -> float:
    """The synergy blending of Eq. 1 must lie in [0, 1] (0: joint space only, 1: on the PCA manifold)."""
    b = float(beta)
    if not 0.0 <= b <= 1.0:
        raise UsageError(f"--beta: the synergy blending of Eq. 1 must be in [0, 1], got {beta}")
    return b
