"""`bgr deploy` (the student on a robot: three processes, safety layer, certificate gate) and `bgr replay RUN`."""

from __future__ import annotations

import argparse
from pathlib import Path

from bgr.cli.flags import backend_flag, output_folder, positive_int
from bgr.errors import MissingFileError, UsageError
from bgr.learn.checkpoint import CheckpointError
from bgr.real.deploy import DeployConfig, DeployError, deploy
from bgr.real.replay import ReplayError, replay
from bgr.real.runtime.config import RealRobotConfig
from bgr.robot.spec import RobotSpecError


def register(sub) -> None:
    dep = sub.add_parser("deploy", help="the student on a robot: three processes, safety layer, certificate gate")
    dep.add_argument("--driver", choices=("sim", "real"), default="sim")
    dep.add_argument("--robot", default="default", help="robot YAML (name or path)")
    dep.add_argument("--checkpoint", default="student", help="'student' (shipped) or a student checkpoint file")
    dep.add_argument("--objects", default="default")
    dep.add_argument("--episodes", type=positive_int, default=20)
    dep.add_argument("--seed", type=int, default=0)
    dep.add_argument("--out", default=None, help="run folder (results.json, record, logs, timing)")
    dep.add_argument("--transport", choices=("shm", "iceoryx2"), default="shm")
    dep.add_argument("--clock", choices=("robot", "wall"), default="robot",
                     help="what the loops pace and stamp on: the robot's clock (joint-state stamps: sim time with "
                          "--driver sim, the driver's clock on the real robot) or the wall clock; default: robot")
    dep.add_argument("--certificate", default=None, help="transfer certificate (default: beside the checkpoint)")
    dep.add_argument("--flexiv-serial", default=None)
    dep.add_argument("--hand-port", default=None)
    backend_flag(dep)
    dep.set_defaults(execute=run_deploy)
    rep = sub.add_parser("replay", help="plots of a `bgr deploy` run folder")
    rep.add_argument("run")
    rep.add_argument("--out", default=None)
    rep.set_defaults(execute=run_replay)


def run_deploy(ns: argparse.Namespace) -> int:
    real = None
    if ns.certificate is not None and not Path(ns.certificate).is_file():
        raise MissingFileError(f"--certificate {ns.certificate}: no such file (expected the certificate.json of "
                               "`bgr transfer`)")
    output_folder(None if ns.out is None else Path(ns.out))
    if ns.driver == "real":
        if not (ns.flexiv_serial and ns.hand_port):
            raise UsageError("--driver real needs --flexiv-serial and --hand-port")
        real = RealRobotConfig(ns.flexiv_serial, ns.hand_port)
    config = DeployConfig(driver=ns.driver, robot=ns.robot, checkpoint=ns.checkpoint, objects=ns.objects,
                          episodes=ns.episodes, seed=ns.seed, out=ns.out, backend=ns.backend,
                          transport=ns.transport, clock=ns.clock, certificate=ns.certificate, real=real)
    try:
        s = deploy(config)
    except (DeployError, CheckpointError, RobotSpecError, FileNotFoundError, ValueError) as err:
        raise UsageError(str(err)) from None
    print(f"{s['episodes']} episodes, objects grasped {100 * s['objects_grasped']:.1f} %, "
          f"per-attempt success {100 * s['per_attempt_success']:.1f} %")
    for loop in ("hand", "arm", "lowlevel"):
        t = s["timing"][loop]
        print(f"{loop:8s} period p50 {1e3 * t['p50_s']:.2f} ms, p99 {1e3 * t['p99_s']:.2f} ms, "
              f"max {1e3 * t['max_s']:.2f} ms (wall clock), overruns {t['overruns']}")
    return 0


def run_replay(ns: argparse.Namespace) -> int:
    try:
        paths = replay(ns.run, ns.out)
    except ReplayError as err:
        raise UsageError(str(err)) from None
    for p in paths:
        print(f"wrote {p}")
    return 0
