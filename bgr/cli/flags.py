"""Flags that several `bgr` commands share, their value types, and the checks that turn flag values into configs.

Values a flag cannot take are UsageErrors that name the flag (argparse's own errors exit 2 too).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from bgr.backends import backend_class
from bgr.errors import BgrError, OutputConflict, UsageError
from bgr.evaluate import DEFAULT_NUM_ENVS
from bgr.learn.remote import ray_available
from bgr.tasks.perturbations import Perturbation, parse_perturbation

EVAL_NUM_ENVS_HELP = f"parallel worlds; episodes stream through them (0: one per episode, at most {DEFAULT_NUM_ENVS})"


def _int_at_least(text: str, low: int, expected: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {value}")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (argparse names the flag in its error)."""
    return _int_at_least(text, 1, "a positive integer")


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0 (0 usually meaning "automatic": all cores, one world per episode)."""
    return _int_at_least(text, 0, "an integer >= 0")


def _finite_float(text: str, ok, expected: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
    if not (math.isfinite(value) and ok(value)):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (a duration, a rate, a learning rate)."""
    return _finite_float(text, lambda v: v > 0, "a finite number > 0")


def non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    return _finite_float(text, lambda v: v >= 0, "a finite number >= 0")


def backend_flag(parser: argparse.ArgumentParser, default: str = "mujoco") -> None:
    parser.add_argument("--backend", default=default,
                        help="physics engine (see `bgr backends`); default: %(default)s")


def robot_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", default="default",
                        help="robot YAML file, or the name of a packaged robot; default: %(default)s")
    parser.add_argument("--asset-dir", type=Path, default=None,
                        help="folder that `asset://` paths in the robot YAML refer to (else $BGR_ASSET_DIR)")


def evaluation_flags(parser: argparse.ArgumentParser, *, policy: str, objects: str, episodes: int,
                     policy_help: str, objects_help: str | None = None, episodes_help: str | None = None) -> None:
    """The flags every evaluating command shares: --policy, --objects, --episodes, --seed, --num-envs, --threads."""
    parser.add_argument("--policy", default=policy, help=f"{policy_help}; default: %(default)s")
    parser.add_argument("--objects", default=objects,
                        help=(objects_help or "object set name (see docs/evaluation.md) or a folder of imported "
                                              "objects") + "; default: %(default)s")
    parser.add_argument("--episodes", type=positive_int, default=episodes,
                        help=(episodes_help or "episodes") + "; default: %(default)s")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed; default: %(default)s")
    parser.add_argument("--num-envs", type=non_negative_int, default=0, help=EVAL_NUM_ENVS_HELP)
    parser.add_argument("--threads", type=non_negative_int, default=0, help="engine threads/workers (0: all cores)")


def perturb_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--perturb", nargs="+", default=None, metavar="FIELD=VALUE",
                        help="evaluate under a perturbation (bgr.tasks.perturbations.Perturbation fields), e.g. "
                             "friction_factor=1.5 kp_factor=0.5 latency_steps=1; default: nominal")


def randomize_flag(parser: argparse.ArgumentParser, what: str) -> None:
    """`--randomize FIELD=VALUES ...` of `bgr train` and `bgr distill` (parsed by parse_randomization)."""
    parser.add_argument("--randomize", nargs="+", default=None, metavar="FIELD=VALUES",
                        help=f"change the domain-randomisation ranges of {what} (bgr.tasks.grasp_lift.Randomization "
                             "fields), e.g. object_friction=0.4,1.2; stored in RUN/config.json, kept on --resume")


def objects_mixture_flag(parser: argparse.ArgumentParser) -> None:
    """`--objects` of `bgr train` and `bgr distill`: a set, a folder or a weighted mixture of them."""
    parser.add_argument("--objects", default="default",
                        help="training objects: a set name, a folder, or a mixture SET[:WEIGHT],... such as "
                             "ycb-proxy:3,default:1 (weights: each set's share of episodes); every set is dealt over "
                             "its objects and scales; random and urdf-blobs are held out; default: %(default)s")


def spawn_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--spawn", default=None, metavar="XMIN,XMAX,YMIN,YMAX",
                        help="object spawn box on the table in world metres (default: the task's 0.45,0.60,-0.12,0.12)")


def collector_flags(parser: argparse.ArgumentParser) -> None:
    """`--collector`, `--workers`, `--ray-address` of `bgr train` and `bgr distill` (docs/scale.md)."""
    parser.add_argument("--collector", choices=("local", "ray"), default=None,
                        help="who steps the worlds: this process (local) or --workers Ray workers, each of --num-envs "
                             "/ --workers worlds and --threads physics threads (ray); default: local")
    parser.add_argument("--workers", type=positive_int, default=None, help="Ray workers of --collector ray; default 1")
    parser.add_argument("--ray-address", default="local", metavar="ADDRESS",
                        help="the Ray cluster of --collector ray: local (a Ray of this machine for the run), auto (the "
                             "cluster `ray start` made here, or $RAY_ADDRESS) or HOST:PORT; may change on --resume; "
                             "default: %(default)s")


def check_collector(ns: argparse.Namespace) -> None:
    """Refuse `--collector ray` without the `ray` extra, and a `--ray-address` a local run would ignore."""
    if ns.collector == "ray":
        if not ray_available():
            raise UsageError("--collector ray: the ray package is not installed (pip install 'bgr[ray]')")
    elif ns.ray_address != "local" and ns.resume is None:
        raise UsageError(f"--ray-address {ns.ray_address}: only a --collector ray run uses a Ray cluster")


def check_backends(*names: str) -> None:
    """Refuse the first engine in `names` that is unknown or not installed (BackendUnavailable, a BgrError)."""
    for name in names:
        backend_class(name)


def flag_value(flag: str, parse, *args):
    """`parse(*args)`, a ValueError from it becoming a UsageError that names `flag`."""
    try:
        return parse(*args)
    except BgrError:
        raise
    except ValueError as err:
        message = str(err)
        raise UsageError(message if flag in message else f"{flag}: {message}") from None


def perturbation_of(items) -> Perturbation:
    """The Perturbation of `--perturb FIELD=VALUE ...` (nominal when not given)."""
    return flag_value("--perturb", parse_perturbation, items or ())


def output_folder(path: Path | None, flag: str = "--out") -> Path | None:
    """`path` when it can be (or already is) a folder; an OutputConflict naming `flag` when a file is in the way."""
    if path is None:
        return None
    blocking = next((p for p in (path, *path.parents) if p.exists() and not p.is_dir()), None)
    if blocking is not None:
        raise OutputConflict(f"{flag} {path}: {blocking} is a file; expected a folder (new or existing)")
    return path


def output_file(path: Path, flag: str = "--out") -> Path:
    """`path` when it can be written as a file; an OutputConflict naming `flag` when it is a folder."""
    if path.is_dir():
        raise OutputConflict(f"{flag} {path}: is a folder; expected a file name")
    output_folder(path.parent, flag)
    return path


def run_config_of(ns: argparse.Namespace, build, frozen: tuple[str, ...]):
    """The run config `build(ns)` of a new `bgr train|distill` run, None when resuming.

    Flags in `frozen` would change a resumed run (its settings are in RUN/config.json): refused.
    """
    if ns.resume is not None:
        given = [f"--{name.replace('_', '-')}" for name in frozen if getattr(ns, name, None) not in (None, [], ())]
        if given:
            raise UsageError(f"{', '.join(given)} cannot change the run in {ns.resume} (its settings are in "
                             "RUN/config.json); start a new run with --out instead")
        return None
    try:
        return build(ns)
    except BgrError:
        raise
    except ValueError as err:   # the run configs check their own fields; their messages name the flag
        raise UsageError(str(err)) from None


def command_line(ns: argparse.Namespace, name: str) -> str:
    """The command that reproduces a run: every option of the parsed `ns` spelled out (defaults too)."""
    parts = ["bgr", name]
    for key, value in vars(ns).items():
        if key in ("execute", "command") or value is None or value is False:
            continue
        flag = "--" + key.replace("_", "-")
        parts += [flag] if value is True else [flag, str(value)]
    return " ".join(parts)
