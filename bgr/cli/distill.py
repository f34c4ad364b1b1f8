"""`bgr distill`: the DAgger student from a frozen teacher, same run-folder conventions (bgr.learn.distill)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from bgr.cli.flags import (backend_flag, check_backends, check_collector, collector_flags, non_negative_float,
                           non_negative_int, objects_mixture_flag, output_folder, positive_int, randomize_flag,
                           robot_flags, run_config_of, spawn_flag)
from bgr.errors import UsageError
from bgr.learn.dagger import DAggerConfig
from bgr.learn.distill import StudentRunConfig, distill_student
from bgr.tasks.grasp_lift import parse_randomization


def register(sub) -> None:
    p = sub.add_parser("distill", help="distill a trained teacher into the blind student with DAgger")
    p.add_argument("--teacher", type=Path, default=None, help="teacher policy file (RUN/policy.pt of `bgr train`)")
    backend_flag(p)
    robot_flags(p)
    objects_mixture_flag(p)
    spawn_flag(p)
    p.add_argument("--student-obs", choices=("q_cmd", "q_tgt", "q"), default="q_cmd",
                   help="student observation besides H frames of hand q: q - q_cmd (the velocity-field command, "
                        "the paper's), q - q_tgt (the policy's target) or nothing (q); default: %(default)s")
    p.add_argument("--init", default=None,
                   help="start the student from this one's weights ('student': the robot's shipped student, or a "
                        "RUN/policy.pt of `bgr distill`; same action space and observation), e.g. to fine-tune it "
                        "on another engine with --backend; default: from scratch")
    p.add_argument("--mix-backends", nargs="+", default=None, metavar="ENGINE",
                   help="a mixed-engine stage: these engines' worlds join --backend's in every DAgger iteration "
                        "(--num-envs split evenly), e.g. `--backend mujoco --mix-backends pybullet --init student` "
                        "to learn a second engine's states without forgetting the first's; default: none")
    p.add_argument("--budget", default=None,
                   help="time ('1h', '45m') or env frames ('2M'); default 1h; with --resume: the new total")
    p.add_argument("--num-envs", type=positive_int, default=64, help="parallel worlds; default: %(default)s")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=non_negative_int, default=0, help="physics threads/workers (0: all cores)")
    p.add_argument("--torch-threads", type=non_negative_int, default=0, help="learner threads (0: torch's default)")
    p.add_argument("--steps-per-env", type=positive_int, default=None, help="DAgger rollout length T per iteration")
    p.add_argument("--beta-iterations", type=non_negative_int, default=None,
                   help="iterations over which the teacher-execution probability falls from 1 to 0")
    p.add_argument("--buffer-size", type=positive_int, default=None,
                   help="aggregated dataset size (most recent samples)")
    p.add_argument("--updates", type=positive_int, default=None, help="Adam steps per iteration")
    p.add_argument("--batch-size", type=positive_int, default=None, help="minibatch size")
    p.add_argument("--lr", type=non_negative_float, default=None, help="Adam learning rate")
    randomize_flag(p, "the DAgger rollouts")
    collector_flags(p)
    p.add_argument("--checkpoint-minutes", type=non_negative_float, default=5.0,
                   help="checkpoint period; default: %(default)s")
    p.add_argument("--out", type=Path, default=None, help="run folder (default: runs/student-DATE)")
    p.add_argument("--resume", type=Path, default=None, help="continue the run in this folder exactly")
    p.set_defaults(execute=run)


def student_config(ns):
    """StudentRunConfig from `bgr distill` flags (DAgger settings stay at their defaults unless given)."""
    dagger = DAggerConfig()
    overrides = {k: getattr(ns, k) for k in ("steps_per_env", "lr", "beta_iterations", "buffer_size", "updates",
                                             "batch_size") if getattr(ns, k) is not None}
    if overrides:
        dagger = replace(dagger, **overrides)
    return StudentRunConfig(teacher="" if ns.teacher is None else str(ns.teacher), backend=ns.backend,
                            robot=ns.robot, asset_dir=None if ns.asset_dir is None else str(ns.asset_dir),
                            objects=ns.objects, num_envs=ns.num_envs, seed=ns.seed, threads=ns.threads,
                            torch_threads=ns.torch_threads, budget=ns.budget or StudentRunConfig.budget,
                            checkpoint_minutes=ns.checkpoint_minutes, dagger=dagger,
                            student_obs=ns.student_obs or "q_cmd",
                            randomization=parse_randomization(ns.randomize),
                            init="" if ns.init is None else str(ns.init),
                            mix_backends=tuple(ns.mix_backends or ()), collector=ns.collector or "local",
                            workers=ns.workers or 1, spawn=ns.spawn or "")


def run(ns) -> int:
    check_backends(ns.backend, *(ns.mix_backends or ()))
    check_collector(ns)
    if ns.resume is None and ns.teacher is None:
        raise UsageError("--teacher PATH (a RUN/policy.pt of `bgr train`) or --resume RUN is required")
    cfg = run_config_of(ns, student_config, frozen=("randomize", "init", "mix_backends", "spawn", "collector",
                                                                 "workers"))
    folder = distill_student(cfg, output_folder(ns.out), ns.resume,
                             budget=ns.budget if ns.resume is not None else None, ray_address=ns.ray_address)
    print(f"student run finished: {folder}/policy.pt")
    return 0
