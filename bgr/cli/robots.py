"""`bgr robots check FILE`: validate a robot YAML, print its summary and porting report;
`bgr robots home FILE`: solve its home posture for the task's palm pose and write it into the YAML."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bgr.backends import available_backends
from bgr.errors import BgrError
from bgr.robot.check import check_robot
from bgr.robot.home import solve_home
from bgr.robot.loader import load_robot, resolve_robot
from bgr.robot.summary import robot_summary
from bgr.robot.yaml_edit import write_arm_home


class RobotsCliError(BgrError, ValueError):
    """A `bgr robots` flag that does not fit."""


def register(sub) -> None:
    robots = sub.add_parser("robots", help="inspect robot YAML files and solve their home posture")
    robots_sub = robots.add_subparsers(dest="robots_command", required=True)
    check = robots_sub.add_parser("check", help="validate a robot YAML, print a summary and a porting report")
    check.add_argument("file", help="robot YAML file, or the name of a packaged robot (e.g. default)")
    check.add_argument("--asset-dir", type=Path, default=None)
    check.add_argument("--engines", default=None,
                       help="comma-separated engines for the self-contact check, or 'none' (default: every installed)")
    check.add_argument("--strict", action="store_true", help="exit with status 1 when the report has warnings")
    check.set_defaults(execute=run_check)
    home = robots_sub.add_parser("home", help="solve arm.home by IK for the task's palm pose and write it")
    home.add_argument("file", help="robot YAML file")
    home.add_argument("--asset-dir", type=Path, default=None)
    home.add_argument("--margin", type=float, default=0.2,
                      help="least distance of every arm joint from its limits, rad; default: %(default)s")
    home.add_argument("--starts", type=int, default=24, help="IK starts (the current home + seeded draws)")
    home.add_argument("--seed", type=int, default=0)
    home.add_argument("--out", type=Path, default=None,
                      help="write the YAML here instead of in place (same folder: relative paths stay valid)")
    home.set_defaults(execute=run_home)


def _engines(text: str | None) -> list[str] | None:
    if text is None:
        return None
    if text == "none":
        return []
    names = [t.strip() for t in text.split(",") if t.strip()]
    missing = [n for n in names if n not in available_backends()]
    if missing:
        raise RobotsCliError(f"--engines: {missing} not installed; installed: {', '.join(available_backends())}")
    return names


def run_check(ns) -> int:
    spec = load_robot(ns.file, asset_dir=ns.asset_dir)
    print(robot_summary(spec))
    report = check_robot(spec, _engines(ns.engines))
    print("\n".join(report.lines))
    print(f"{len(report.warnings)} warning(s)" + "".join(f"\n  - {w}" for w in report.warnings))
    return 1 if ns.strict and report.warnings else 0


def run_home(ns) -> int:
    if ns.starts < 1:
        raise RobotsCliError(f"--starts: expected a positive integer, got {ns.starts}")
    spec = load_robot(ns.file, asset_dir=ns.asset_dir)
    sol = solve_home(spec, margin=ns.margin, starts=ns.starts, seed=ns.seed)
    out = write_arm_home(resolve_robot(ns.file), sol.q, ns.out)
    load_robot(out, asset_dir=ns.asset_dir)          # the written file loads (relative paths, limits)
    print(f"home: [{', '.join(f'{v:.4f}' for v in sol.q)}]")
    print(f"palm pose error {1000 * sol.position_error:.3f} mm, {np.degrees(sol.angle_error):.4f} deg; "
          f"every joint >= {sol.min_margin:.3f} rad from its limits ({sol.converged_starts} of {ns.starts} starts "
          f"converged); wrote {out}")
    if sol.low_links:
        print(f"warning: no solution keeps every arm link above the palm face: {', '.join(sol.low_links)} reach "
              "deeper than the hand (turn the hand mount about the flange; bgr robots check shows by how much)")
    return 0
