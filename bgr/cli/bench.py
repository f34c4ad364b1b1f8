"""`bgr bench`: physics and env throughput of a backend against the engine's raw loop (bgr.benchmark); `--qp`: the QP arm's solve time."""

from __future__ import annotations

from pathlib import Path

from bgr.benchmark import SCALING_WORLDS, format_bench, format_scaling, run_bench, run_scaling
from bgr.cli.flags import (backend_flag, check_backends, flag_value, output_folder, positive_float, positive_int,
                           robot_flags)
from bgr.control.qp_bench import bench_qp, format_qp_bench
from bgr.errors import UsageError
from bgr.io import atomic_write_json
from bgr.learn.remote import ray_available


def register(sub) -> None:
    p = sub.add_parser("bench", help="physics and environment throughput against the raw engine loop")
    backend_flag(p)
    robot_flags(p)
    p.add_argument("--num-envs", type=positive_int, default=32)
    p.add_argument("--seconds", type=positive_float, default=1.0, help="time per measurement and round")
    p.add_argument("--rounds", type=positive_int, default=5, help="interleaved rounds; medians are reported")
    p.add_argument("--qp", action="store_true",
                   help="instead: the QP arm controller's time per control step (median, p99; docs/benchmarks.md)")
    p.add_argument("--qp-steps", type=positive_int, default=1000, help="--qp: control steps timed")
    p.add_argument("--scaling", action="store_true",
                   help="instead: physics steps/s against the number of worlds (--worlds), and with --ray-workers "
                        "the teacher collector's frames/s on Ray against the local one (DIR/scaling.json)")
    p.add_argument("--worlds", default=",".join(map(str, SCALING_WORLDS)), help="--scaling world counts; "
                   "default: %(default)s")
    p.add_argument("--threads", type=positive_int, default=2, help="--scaling physics threads; default: %(default)s")
    p.add_argument("--ray-workers", default="", metavar="K,...",
                   help="--scaling: also the Ray collector with each number of workers, e.g. 1,2 (needs the ray "
                        "extra); default: none")
    p.add_argument("--ray-address", default="local", help="the Ray cluster of --ray-workers (docs/scale.md)")
    p.add_argument("--out", type=Path, default=None, help="write DIR/bench.json (DIR/scaling.json with --scaling)")
    p.set_defaults(execute=run)


def positive_ints(text: str) -> tuple[int, ...]:
    """'1,4,16' -> (1, 4, 16); every entry a positive integer."""
    values = tuple(int(v) for v in text.split(",") if v.strip())
    if not values or min(values) < 1:
        raise ValueError(f"expected comma-separated positive integers, got {text!r}")
    return values


def run(ns) -> int:
    out = output_folder(ns.out)
    if ns.qp and ns.scaling:
        raise UsageError("--qp and --scaling: expected one of them")
    if ns.qp:
        result = bench_qp(ns.qp_steps, robot=ns.robot, asset_dir=ns.asset_dir)
        print(format_qp_bench(result))
    elif ns.scaling:
        check_backends(ns.backend)
        workers = flag_value("--ray-workers", positive_ints, ns.ray_workers) if ns.ray_workers else ()
        if workers and not ray_available():
            raise UsageError("--ray-workers: the ray package is not installed (pip install 'bgr[ray]')")
        result = run_scaling(ns.backend, ns.robot, flag_value("--worlds", positive_ints, ns.worlds), ns.threads,
                             ns.seconds, ns.rounds, workers, address=ns.ray_address, asset_dir=ns.asset_dir)
        print(format_scaling(result))
        if out is not None:
            print(f"wrote {atomic_write_json(out / 'scaling.json', result)}")
        return 0
    else:
        check_backends(ns.backend)
        result = run_bench(ns.backend, ns.robot, ns.num_envs, ns.seconds, ns.rounds, ns.asset_dir)
        print(format_bench(result))
    if out is not None:
        print(f"wrote {atomic_write_json(out / 'bench.json', result)}")
    return 0
