"""`bgr analyze-score`: the grasp score against Ferrari-Canny epsilon (bgr.experiments.analyze_score)."""

from __future__ import annotations

from pathlib import Path

from bgr.cli.flags import (backend_flag, check_backends, evaluation_flags, non_negative_float, output_folder,
                           positive_float, robot_flags)
from bgr.evaluate import EvalRequest
from bgr.experiments.analyze_score import PAPER_RHO, analyze_score, command_line, rho_text, write_outputs
from bgr.tasks.grasp_lift.evaluation import EvalProtocol


def register(sub) -> None:
    p = sub.add_parser("analyze-score", help="grasp score vs Ferrari-Canny epsilon: Spearman rho and the aligned figure")
    backend_flag(p)
    robot_flags(p)
    evaluation_flags(p, policy="student", objects="default", episodes=200,
                     policy_help="student or teacher (the shipped policies), scripted, or a checkpoint file")
    p.add_argument("--arm", choices=("own", "timer"), default="own",
                   help="own: the method's arm (learned: grasp-score FSM); timer: lift 5 s after engaging")
    p.add_argument("--window", type=positive_float, default=30.0, help="seconds per episode; default: %(default)s")
    p.add_argument("--before", type=non_negative_float, default=2.0,
                   help="figure: seconds shown before the lift; default: %(default)s")
    p.add_argument("--after", type=non_negative_float, default=6.0,
                   help="figure: seconds shown after the lift; default: %(default)s")
    p.add_argument("--out", type=Path, default=Path("score_analysis"),
                   help="folder for results.json, report.md and score_epsilon.png; default: %(default)s")
    p.set_defaults(execute=run)


def run(ns) -> int:
    check_backends(ns.backend)
    out = output_folder(ns.out)
    req = EvalRequest(backend=ns.backend, robot=ns.robot, asset_dir=ns.asset_dir, policy=ns.policy,
                      objects=ns.objects, episodes=ns.episodes, seed=ns.seed, num_envs=ns.num_envs, threads=ns.threads,
                      arm=None if ns.arm == "own" else ns.arm, protocol=EvalProtocol(window_s=ns.window))
    summary = analyze_score(req, ns.before, ns.after, progress=True)
    rho = summary["rho"]
    for cohort in ("success", "failure", "all"):
        print(f"rho {cohort:8s} {rho_text(rho[f'rho_{cohort}']):>6s}  ({rho[f'n_{cohort}']} episodes, "
              f"{rho[f'excluded_{cohort}']} excluded)   paper {PAPER_RHO[f'rho_{cohort}']:+.2f}")
    for path in write_outputs(summary, out, command_line(req, ns.before, ns.after, out)):
        print(f"wrote {path}")
    return 0
