"""`bgr ablate`: the paper's Table III for one policy (bgr.experiments.ablate)."""

from __future__ import annotations

from pathlib import Path

from bgr.cli.flags import backend_flag, check_backends, evaluation_flags, output_folder, robot_flags
from bgr.experiments.ablate import KD_RULES, AblationSettings, run_ablation

def register(sub) -> None:
    p = sub.add_parser("ablate", help="the paper's Table III: beta, student observation and controller ablations")
    backend_flag(p)
    robot_flags(p)
    evaluation_flags(p, policy="student", objects="ycb-proxy", episodes=200,
                     policy_help="student or teacher (shipped), or a RUN/policy.pt",
                     objects_help="evaluation object set or folder", episodes_help="episodes per cell")
    p.add_argument("--blocks", default="pca,obs,controller",
                   help="comma-separated subset of pca,obs,controller; default: %(default)s")
    p.add_argument("--train-budget", default="60m",
                   help="budget of each teacher variant (time or env frames, as `bgr train --budget`); "
                        "default: %(default)s (the shipped teacher's)")
    p.add_argument("--distill-budget", default="25m",
                   help="budget of each student variant (as `bgr distill --budget`); default: %(default)s "
                        "(the shipped student's)")
    p.add_argument("--teacher", type=Path, default=None,
                   help="teacher the observation variants distil from (default: the robot's shipped teacher)")
    p.add_argument("--kd-rule", choices=KD_RULES, default="sqrt",
                   help="kp rows: kd times sqrt(factor) (same damping ratio, like the training randomisation) "
                        "or kd unchanged; default: %(default)s")
    p.add_argument("--retrain-choice", action="store_true",
                   help="also train the method's own beta and observation at the variants' budgets (fair rows)")
    p.add_argument("--train-dir", type=Path, default=None,
                   help="folder of the trained variants' run folders (default: OUT/train); give another ablation's "
                        "to reuse its variants, e.g. for a second object set")
    p.add_argument("--out", type=Path, required=True, help="output folder (rerun with the same folder to resume)")
    p.set_defaults(execute=run)


def ablation_settings(ns):
    """AblationSettings of `bgr ablate` flags."""
    return AblationSettings(out=str(output_folder(ns.out)), policy=str(ns.policy), backend=ns.backend, robot=ns.robot,
                            asset_dir=None if ns.asset_dir is None else str(ns.asset_dir), objects=ns.objects,
                            episodes=ns.episodes, seed=ns.seed, num_envs=ns.num_envs, threads=ns.threads,
                            blocks=tuple(b.strip() for b in ns.blocks.split(",") if b.strip()),
                            train_budget=ns.train_budget, distill_budget=ns.distill_budget,
                            teacher=None if ns.teacher is None else str(ns.teacher), kd_rule=ns.kd_rule,
                            retrain_choice=ns.retrain_choice,
                            train_dir=None if ns.train_dir is None else str(output_folder(ns.train_dir, "--train-dir")))


def run(ns) -> int:
    check_backends(ns.backend)
    settings = ablation_settings(ns)
    result = run_ablation(settings)
    print((Path(settings.out) / "table3.md").read_text())
    print(f"wrote {Path(settings.out) / 'table3.md'} and table3.json "
          f"({'complete' if result['complete'] else 'partial'})")
    return 0
