"""`bgr train`: the privileged PPO teacher, in a run folder with logs, checkpoints and exact resume (bgr.learn.train)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from bgr.cli.flags import (backend_flag, check_backends, check_collector, collector_flags, non_negative_float,
                           non_negative_int, objects_mixture_flag, output_folder, positive_int, randomize_flag,
                           robot_flags, run_config_of, spawn_flag)
from bgr.learn.ppo import PPOConfig
from bgr.learn.train import TeacherRunConfig, check_beta, train_teacher
from bgr.objects.library import object_mixture
from bgr.robot.loader import load_robot
from bgr.tasks.grasp_lift import GraspLiftConfig, parse_randomization, parse_spawn, with_workspace


def register(sub) -> None:
    p = sub.add_parser("train", help="train the privileged PPO teacher (run folder, logs, checkpoints)")
    backend_flag(p)
    robot_flags(p)
    objects_mixture_flag(p)
    spawn_flag(p)
    p.add_argument("--budget", default=None,
                   help="time ('2h', '45m') or env frames ('5M'); default 2h; with --resume: the new total")
    p.add_argument("--num-envs", type=positive_int, default=64, help="parallel worlds; default: %(default)s")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=non_negative_int, default=0, help="physics threads/workers (0: all cores)")
    p.add_argument("--torch-threads", type=non_negative_int, default=0, help="learner threads (0: torch's default)")
    p.add_argument("--steps-per-env", type=positive_int, default=None, help="PPO rollout length T per iteration")
    p.add_argument("--lr", type=non_negative_float, default=None, help="Adam learning rate")
    p.add_argument("--epochs", type=positive_int, default=None, help="PPO epochs per iteration")
    p.add_argument("--beta", type=float, default=None,
                   help="synergy blending of Eq. 1 in [0, 1] (0: joint space, 1: on the PCA manifold); "
                        "default 0.5; stored in RUN/config.json and the policy, kept on --resume")
    randomize_flag(p, "the teacher's episodes")
    p.add_argument("--init", default=None, metavar="RUN|POLICY",
                   help="fine-tune instead of starting from scratch: a teacher run folder (its actor and critic; "
                        "same robot), a teacher policy file (its actor; same hand), or `teacher` for the shipped "
                        "teacher of the robot's hand; same network and beta")
    p.add_argument("--critic-warmup", type=non_negative_int, default=None, metavar="ITERATIONS",
                   help="first iterations that train the critic only; default: 20 with a policy --init (which "
                        "brings no critic), else 0")
    p.add_argument("--mix-backends", nargs="+", default=None, metavar="ENGINE",
                   help="a mixed-engine run: these engines' worlds join --backend's in every PPO iteration "
                        "(--num-envs split evenly); default: none")
    collector_flags(p)
    p.add_argument("--checkpoint-minutes", type=non_negative_float, default=5.0,
                   help="checkpoint period; default: %(default)s")
    p.add_argument("--out", type=Path, default=None, help="run folder (default: runs/teacher-DATE)")
    p.add_argument("--resume", type=Path, default=None, help="continue the run in this folder exactly")
    p.set_defaults(execute=run)


def teacher_config(ns):
    """TeacherRunConfig from `bgr train` flags (PPO sizes and the task stay at their defaults unless given);
    run_config_of turns the ValueErrors of the parsers into UsageErrors."""
    ppo = PPOConfig()
    overrides = {k: getattr(ns, k) for k in ("steps_per_env", "lr", "epochs") if getattr(ns, k) is not None}
    warmup = ns.critic_warmup
    if warmup is None:
        warmup = 20 if ns.init is not None and (ns.init == "teacher" or Path(ns.init).is_file()) else 0
    if warmup:
        overrides["critic_warmup_iterations"] = warmup
    if overrides:
        ppo = replace(ppo, **overrides)
    # The robot YAML's workspace spawn box, --spawn over it.
    task = with_workspace(GraspLiftConfig(), load_robot(ns.robot, asset_dir=ns.asset_dir).workspace)
    if ns.beta is not None:
        task = replace(task, beta=check_beta(ns.beta))
    if ns.randomize:
        task = replace(task, randomization=parse_randomization(ns.randomize, task.randomization))
    if ns.spawn:
        spawn_x, spawn_y = parse_spawn(ns.spawn)
        task = replace(task, spawn_x=spawn_x, spawn_y=spawn_y)
    object_mixture(ns.objects, training=True)     # refuse a bad or held-out object set before anything runs
    return TeacherRunConfig(backend=ns.backend, robot=ns.robot,
                            asset_dir=None if ns.asset_dir is None else str(ns.asset_dir), objects=ns.objects,
                            num_envs=ns.num_envs, seed=ns.seed, threads=ns.threads,
                            torch_threads=ns.torch_threads, budget=ns.budget or TeacherRunConfig.budget,
                            checkpoint_minutes=ns.checkpoint_minutes, ppo=ppo, task=task,
                            mix_backends=tuple(ns.mix_backends or ()), collector=ns.collector or "local",
                            workers=ns.workers or 1,
                            init="" if ns.init is None else str(ns.init))


def run(ns) -> int:
    check_backends(ns.backend, *(ns.mix_backends or ()))
    check_collector(ns)
    cfg = run_config_of(ns, teacher_config, frozen=("beta", "randomize", "init", "critic_warmup", "mix_backends",
                                                                "spawn", "collector", "workers"))
    folder = train_teacher(cfg, output_folder(ns.out), ns.resume, budget=ns.budget if ns.resume is not None else None,
                           ray_address=ns.ray_address)
    print(f"teacher run finished: {folder}/policy.pt")
    return 0
