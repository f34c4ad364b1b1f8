"""`bgr bench`: physics and env throughput of a backend against the engine's raw loop (bgr.benchmark); `--qp`: the QP arm's solve time."""

from __future__ import annotations

from pathlib import Path

from bgr.benchmark import format_bench, run_bench
from bgr.control.qp_bench import bench_qp, format_qp_bench
from bgr.cli.flags import backend_flag, check_backends, output_folder, positive_float, positive_int, robot_flags
from bgr.io import atomic_write_json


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
    p.add_argument("--out", type=Path, default=None, help="write DIR/bench.json")
    p.set_defaults(execute=run)


def run(ns) -> int:
    out = output_folder(ns.out)
    if ns.qp:
        result = bench_qp(ns.qp_steps, robot=ns.robot, asset_dir=ns.asset_dir)
        print(format_qp_bench(result))
    else:
        check_backends(ns.backend)
        result = run_bench(ns.backend, ns.robot, ns.num_envs, ns.seconds, ns.rounds, ns.asset_dir)
        print(format_bench(result))
    if out is not None:
        print(f"wrote {atomic_write_json(out / 'bench.json', result)}")
    return 0
