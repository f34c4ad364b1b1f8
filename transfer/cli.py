"""`bgr transfer`: run the transfer suite for a checkpoint and write its report and certificate (or check one)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bgr.transfer.sweep import SWEEP_NAMES

DEFAULT_ENGINES = "mujoco,pybullet,sapien"


def _engines(values: list[str]) -> tuple[str, ...]:
    """`--engines mujoco,sapien` or `--engines mujoco sapien`."""
    names = tuple(n for v in values for n in v.split(",") if n)
    if not names:
        raise ValueError("--engines: expected at least one engine name")
    return names


def add_transfer_parser(sub, robot_args) -> None:
    """Register `bgr transfer` on the top-level subparsers `sub` (`robot_args` adds --robot/--asset-dir)."""
    p = sub.add_parser("transfer", help="sim-to-sim transfer suite: engines x perturbations, report and certificate",
                       description=__doc__)
    p.add_argument("--checkpoint", required=True,
                   help="student or teacher (the robot's shipped policies) or a checkpoint file (RUN/policy.pt)")
    robot_args(p)
    p.add_argument("--objects", default="ycb-proxy", help="object set name or folder; default: %(default)s")
    p.add_argument("--engines", nargs="+", default=None,
                   help=f"engines, comma- or space-separated; default: {DEFAULT_ENGINES}")
    p.add_argument("--quick", action="store_true",
                   help="MuJoCo: 32 nominal episodes and the whole sweep at 32; PyBullet, SAPIEN: 24 nominal and "
                        "3 cells at 12 (~10 min here; never certifies: too few episodes)")
    p.add_argument("--episodes", type=int, default=None,
                   help="episodes per perturbation cell (default: 64; quick: 32 on MuJoCo, 12 elsewhere)")
    p.add_argument("--nominal-episodes", type=int, default=None,
                   help="episodes per nominal cell (default: 200; quick: 32 on MuJoCo, 24 elsewhere)")
    p.add_argument("--perturbations", nargs="+", default=None, metavar="NAME",
                   help=f"only these sweep cells (names as in the report: {', '.join(SWEEP_NAMES)}); "
                        "'none': the nominal engine matrix only")
    p.add_argument("--seed", type=int, default=0, help="one seed for every cell; default: %(default)s")
    p.add_argument("--window", type=float, default=None, help="evaluation window in s (default: the protocol's 30 s)")
    p.add_argument("--training-engine", default=None,
                   help="engine the drops are measured against (default: the checkpoint's run config, else mujoco)")
    p.add_argument("--thresholds", type=Path, default=None,
                   help="YAML file overriding fields of the shipped thresholds (bgr/transfer/thresholds.yaml)")
    p.add_argument("--threads", type=int, default=0, help="engine threads/workers (0: all cores)")
    p.add_argument("--out", type=Path, default=None,
                   help="report folder; a rerun with the same folder skips finished cells "
                        "(default: runs/transfer-<checkpoint sha12>-quick|full)")
    p.add_argument("--verify", type=Path, default=None, metavar="CERTIFICATE",
                   help="only check CERTIFICATE for this checkpoint and robot (exit 0: accepted, 1: refused)")
    p.set_defaults(func=run_transfer_cli)


def run_transfer_cli(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from bgr.backends import BackendUnavailable, backend_class
    from bgr.robot.loader import load_robot
    from bgr.robot.spec import RobotSpecError
    from bgr.tasks.evaluation import EvalProtocol
    from bgr.transfer.cellstore import TransferError
    from bgr.transfer.certificate import CertificateError, require_certificate
    from bgr.transfer.suite import run_transfer
    from bgr.transfer.thresholds import ThresholdsError

    try:
        if args.verify is not None:     # hashes only: the robot YAML is not loaded unless a shipped name needs it
            cert = require_certificate(args.checkpoint, args.robot, args.verify)
            print(f"accepted: {cert.path} certifies {args.checkpoint} on robot {args.robot}")
            return 0
        spec = load_robot(args.robot, asset_dir=args.asset_dir)
        engines = _engines(args.engines or [DEFAULT_ENGINES])
        for name in engines:
            backend_class(name)
        protocol = EvalProtocol() if args.window is None else replace(EvalProtocol(), window_s=args.window)
        report = run_transfer(args.checkpoint, spec, objects=args.objects, engines=engines, quick=args.quick,
                              episodes=args.episodes, seed=args.seed, out=args.out,
                              nominal_episodes=args.nominal_episodes,
                              perturbations=tuple(args.perturbations) if args.perturbations else None,
                              thresholds=args.thresholds, training_engine=args.training_engine, protocol=protocol,
                              threads=args.threads, asset_dir=args.asset_dir)
    except CertificateError as err:
        print(f"refused: {err}", file=sys.stderr)
        return 1
    except (BackendUnavailable, RobotSpecError, ThresholdsError, TransferError, FileNotFoundError, ValueError) as err:
        print(f"bgr: error: {err}", file=sys.stderr)
        return 2
    nominal = ", ".join(f"{e} {100 * s:.1f} %" for e, s in report["nominal"].items())
    print(f"nominal success: {nominal}")
    print(f"certificate: {'PASS' if report['verdict']['passed'] else 'FAIL'} "
          f"({', '.join(r['rule'] for r in report['verdict']['rules'] if not r['passed']) or 'all rules met'})")
    out = report["out"]
    print(f"wrote {out}/transfer.json, transfer.md, transfer_success.png, transfer_drop.png, certificate.json")
    return 0
