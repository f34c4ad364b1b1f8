"""`bgr transfer`: run the transfer suite for a checkpoint and write its report and certificate (or check one)."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from bgr.cli.flags import check_backends, non_negative_int, output_folder, positive_float, positive_int, robot_flags
from bgr.errors import UsageError
from bgr.robot.loader import load_robot
from bgr.tasks.grasp_lift.evaluation import EvalProtocol
from bgr.transfer.certificate import CertificateError, require_certificate
from bgr.transfer.suite import run_transfer
from bgr.transfer.sweep import SWEEP_NAMES

DEFAULT_ENGINES = "mujoco,pybullet,sapien"
REFUSED = 1   # --verify: the certificate does not cover this checkpoint and robot


def register(sub) -> None:
    p = sub.add_parser("transfer", help="sim-to-sim transfer suite: engines x perturbations, report and certificate",
                       description=__doc__)
    p.add_argument("--checkpoint", required=True,
                   help="student or teacher (the robot's shipped policies) or a checkpoint file (RUN/policy.pt)")
    robot_flags(p)
    p.add_argument("--objects", default="ycb-proxy", help="object set name or folder; default: %(default)s")
    p.add_argument("--engines", nargs="+", default=None,
                   help=f"engines, comma- or space-separated; default: {DEFAULT_ENGINES}")
    p.add_argument("--quick", action="store_true",
                   help="MuJoCo: 32 nominal episodes and the whole sweep at 32; PyBullet, SAPIEN: 24 nominal and "
                        "3 cells at 12 (~10 min here; never certifies: too few episodes)")
    p.add_argument("--episodes", type=positive_int, default=None,
                   help="episodes per perturbation cell (default: 64; quick: 32 on MuJoCo, 12 elsewhere)")
    p.add_argument("--nominal-episodes", type=positive_int, default=None,
                   help="episodes per nominal cell (default: 200; quick: 32 on MuJoCo, 24 elsewhere)")
    p.add_argument("--perturbations", nargs="+", default=None, metavar="NAME",
                   help=f"only these sweep cells (names as in the report: {', '.join(SWEEP_NAMES)}); "
                        "'none': the nominal engine matrix only")
    p.add_argument("--seed", type=int, default=0, help="one seed for every cell; default: %(default)s")
    p.add_argument("--window", type=positive_float, default=None,
                   help="evaluation window in s (default: the protocol's 30 s)")
    p.add_argument("--training-engine", default=None,
                   help="engine the drops are measured against (default: the checkpoint's run config, else mujoco)")
    p.add_argument("--thresholds", type=Path, default=None,
                   help="YAML file overriding fields of the shipped thresholds (bgr/transfer/thresholds.yaml)")
    p.add_argument("--threads", type=non_negative_int, default=0, help="engine threads/workers (0: all cores)")
    p.add_argument("--out", type=Path, default=None,
                   help="report folder; a rerun with the same folder skips finished cells "
                        "(default: runs/transfer-<checkpoint sha12>-quick|full)")
    p.add_argument("--verify", type=Path, default=None, metavar="CERTIFICATE",
                   help="only check CERTIFICATE for this checkpoint and robot (exit 0: accepted, 1: refused)")
    p.set_defaults(execute=run)


def engine_names(values: list[str]) -> tuple[str, ...]:
    """`--engines mujoco,sapien` or `--engines mujoco sapien`."""
    names = tuple(n for v in values for n in v.split(",") if n)
    if not names:
        raise UsageError("--engines: expected at least one engine name")
    return names


def run(ns) -> int:
    if ns.verify is not None:     # hashes only: the robot YAML is not loaded unless a shipped name needs it
        try:
            cert = require_certificate(ns.checkpoint, ns.robot, ns.verify)
        except CertificateError as err:
            print(f"refused: {err}", file=sys.stderr)
            return REFUSED
        print(f"accepted: {cert.path} certifies {ns.checkpoint} on robot {ns.robot}")
        return 0
    return run_suite(ns)


def run_suite(ns) -> int:
    spec = load_robot(ns.robot, asset_dir=ns.asset_dir)
    engines = engine_names(ns.engines or [DEFAULT_ENGINES])
    check_backends(*engines)
    protocol = EvalProtocol() if ns.window is None else replace(EvalProtocol(), window_s=ns.window)
    report = run_transfer(ns.checkpoint, spec, objects=ns.objects, engines=engines, quick=ns.quick,
                          episodes=ns.episodes, seed=ns.seed, out=output_folder(ns.out),
                          nominal_episodes=ns.nominal_episodes,
                          perturbations=tuple(ns.perturbations) if ns.perturbations else None,
                          thresholds=ns.thresholds, training_engine=ns.training_engine, protocol=protocol,
                          threads=ns.threads, asset_dir=ns.asset_dir)
    nominal = ", ".join(f"{e} {100 * s:.1f} %" for e, s in report["nominal"].items())
    print(f"nominal success: {nominal}")
    print(f"certificate: {'PASS' if report['verdict']['passed'] else 'FAIL'} "
          f"({', '.join(r['rule'] for r in report['verdict']['rules'] if not r['passed']) or 'all rules met'})")
    print(f"wrote {report['out']}/transfer.json, transfer.md, transfer_success.png, transfer_drop.png, certificate.json")
    return 0
