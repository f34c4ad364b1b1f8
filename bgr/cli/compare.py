"""`bgr compare-backends`: the same evaluation on several engines, one table (bgr.experiments.compare)."""

from __future__ import annotations

from pathlib import Path

from bgr.backends import available_backends
from bgr.cli.flags import (check_backends, command_line, non_negative_int, output_folder, perturb_flag, perturbation_of,
                           positive_int, robot_flags)
from bgr.evaluate import EvalRequest
from bgr.experiments.compare import compare_backends, comparison_table, comparison_title, write_comparison


def register(sub) -> None:
    p = sub.add_parser("compare-backends", help="the same evaluation on several engines, one table")
    p.add_argument("--backends", default="", help="comma-separated engines (default: every installed one)")
    robot_flags(p)
    p.add_argument("--policy", default="scripted")
    p.add_argument("--episodes", type=positive_int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=non_negative_int, default=0)
    p.add_argument("--objects", default="default", help="object set name or folder; default: %(default)s")
    p.add_argument("--arm", choices=("own", "timer"), default="own", help="as for `bgr eval`")
    p.add_argument("--task", choices=("static", "dynamic"), default="static", help="as for `bgr eval`")
    perturb_flag(p)
    p.add_argument("--out", type=Path, default=None, help="write DIR/compare.json and DIR/compare.md")
    p.set_defaults(execute=run)


def run(ns) -> int:
    backends = tuple(ns.backends.split(",")) if ns.backends else tuple(available_backends())
    check_backends(*backends)
    out = output_folder(ns.out)
    req = EvalRequest(robot=ns.robot, asset_dir=ns.asset_dir, policy=ns.policy, objects=ns.objects,
                      episodes=ns.episodes, seed=ns.seed, threads=ns.threads, arm=None if ns.arm == "own" else ns.arm,
                      task=ns.task, perturbation=perturbation_of(ns.perturb))
    results = compare_backends(backends, req)
    title = comparison_title(req, results)
    for r in results.values():
        r["command"] = command_line(ns, "compare-backends")
    print(title)
    print(comparison_table(results))
    if out is not None:
        json_path, md_path = write_comparison(out, results, title)
        print(f"wrote {json_path} and {md_path}")
    return 0
