"""`bgr score-trace`: a learned policy's grasp score against its contacts over time (bgr.experiments.score_trace)."""

from __future__ import annotations

import json
from pathlib import Path

from bgr.cli.flags import (backend_flag, check_backends, non_negative_int, output_file, positive_float, positive_int,
                           robot_flags)
from bgr.experiments.score_trace import crossing_report, plot_traces, record_traces


def register(sub) -> None:
    p = sub.add_parser("score-trace", help="grasp score and contacts over time for a learned policy")
    backend_flag(p)
    robot_flags(p)
    p.add_argument("--policy", default="student", help="student, teacher or a checkpoint file")
    p.add_argument("--episodes", type=positive_int, default=16)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--window", type=positive_float, default=10.0, help="seconds per episode")
    p.add_argument("--plot", type=non_negative_int, default=4, help="episodes to draw")
    p.add_argument("--out", type=Path, default=Path("score_trace.png"))
    p.set_defaults(execute=run)


def run(ns) -> int:
    check_backends(ns.backend)
    out = output_file(ns.out)
    tr = record_traces(ns.policy, ns.robot, ns.episodes, ns.seed, ns.backend, ns.window)
    report = crossing_report(tr)
    print(json.dumps({k: report[k] for k in ("episodes", "crossed", "crossed_before_contact")}))
    print(f"wrote {plot_traces(tr, out, count=ns.plot)}")
    return 0
