"""Solve time of the QP arm per control step (median, p99), on the default robot reaching past obstacles.

`python -m bgr.control.qp_bench [--steps N]` prints JSON; `bgr bench --qp` can call `bench_qp`. The
palm is driven from home toward targets below a box, beside a sphere and a capsule and near the
table (so collision rows are active on most steps), re-targeted every 100 steps.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

from bgr.control.collision import Box, Capsule, Plane, Sphere, arm_capsules
from bgr.control.lowlevel import LowLevelConfig, palm_jacobian_and_twist
from bgr.control.qp_arm import QPArmController, QPStatus
from bgr.geometry import mat_to_pose
from bgr.kinematics import palm_chain
from bgr.robot.loader import load_robot


def bench_qp(steps: int = 1000, seed: int = 0, robot: str = "default", asset_dir=None) -> dict:
    """Per-step wall times (ms) of the whole QP step and of OSQP alone, with status counts."""
    spec = load_robot(robot, asset_dir=asset_dir)
    chain = palm_chain(spec)
    cfg = LowLevelConfig()
    obstacles = [Box([0.5, 0.0, 0.2], [0.05, 0.05, 0.02]), Sphere([0.4, 0.15, 0.25], 0.04),
                 Capsule([0.6, -0.2, 0.1], [0.6, -0.2, 0.35], 0.03), Plane(0.0)]
    qp = QPArmController(chain, 1, spec.arm.lower, spec.arm.upper, 1.5, cfg.dt * cfg.nstep, home=spec.arm_home,
                         capsules=arm_capsules(spec, chain), obstacles=obstacles)
    rng = np.random.default_rng(seed)
    home = spec.arm_home[None].copy()
    q, step_ms, osqp_ms, status = home.copy(), [], [], []
    target = mat_to_pose(chain.fk(home))
    for k in range(steps):
        if k % 100 == 0:
            q = home.copy()
            target = mat_to_pose(chain.fk(home))
            target[:, :3] += [rng.uniform(-0.15, 0.15), rng.uniform(-0.15, 0.15), -rng.uniform(0.1, 0.25)]
        t0 = time.perf_counter()
        J, twist = palm_jacobian_and_twist(chain, q, target, cfg)
        qd, st = qp.solve(q, J, twist)
        step_ms.append(1e3 * (time.perf_counter() - t0))
        if qp.osqp_time[0] > 0:
            osqp_ms.append(1e3 * qp.osqp_time[0])
        status.append(int(st[0]))
        q = np.clip(q + qd * qp.h, spec.arm.lower, spec.arm.upper)
    pct = lambda x, p: float(np.percentile(x, p)) if len(x) else float("nan")
    return {
        "steps": steps, "rows": qp.n_rows, "osqp_steps": len(osqp_ms),
        "step_ms": {"median": pct(step_ms, 50), "p99": pct(step_ms, 99)},
        "osqp_ms": {"median": pct(osqp_ms, 50), "p99": pct(osqp_ms, 99)},
        "status": {s.name: status.count(int(s)) for s in QPStatus},
        "machine": f"{platform.processor() or platform.machine()}, {platform.python_version()}",
    }


def format_qp_bench(result: dict) -> str:
    """The terminal table of bench_qp's figures."""
    s, o = result["step_ms"], result["osqp_ms"]
    status = ", ".join(f"{k} {v}" for k, v in result["status"].items() if v)
    return "\n".join([
        f"QP arm, {result['steps']} control steps, {result['rows']} constraint rows ({result['machine']})",
        f"  OSQP update + solve ({result['osqp_steps']} steps with active rows): median {o['median']:.2f} ms, p99 {o['p99']:.2f} ms",
        f"  whole QP step (FK, Jacobian, distances, rows, solve):  median {s['median']:.2f} ms, p99 {s['p99']:.2f} ms",
        f"  status: {status}"])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    print(json.dumps(bench_qp(args.steps, args.seed), indent=2))


if __name__ == "__main__":
    main()
