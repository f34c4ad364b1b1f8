"""GPU benchmark of the MuJoCo Warp backend: physics steps/s of N worlds of the default scene, and the env's policy steps/s.

Run on a machine with a CUDA GPU (issue 20 part 4), from the repository root with bgr[warp] installed:

    python scripts/gpu_warp_bench.py --num-envs 4096 --seconds 20 --out runs/gpu-bench

It refuses to run without CUDA (`bgr: error: ...`, exit 2): CPU figures come from `bgr bench`.
Budget: kernel compilation for CUDA (~1-3 min from a clean cache), then two timed phases of
--seconds each after a warm-up; under 5 minutes with the defaults. Writes DIR/gpu_bench.json.

Phase 1, physics: every world holds the home posture over a resting object (the `bgr bench`
workload), 21 physics steps per `step` call, timed after one warm-up call.
Phase 2, env: GraspLiftEnv on the same backend under seeded random actions; its per-step work
(IK, velocity field, observations, rewards) runs on the host in numpy, so this measures the copy
to and from the device too (issue 20 part 2 moves that work onto the device).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

from bgr.backends import make_backend
from bgr.envs.grasp_lift import GraspLiftEnv
from bgr.errors import UsageError
from bgr.io import atomic_write_json
from bgr.objects.library import default_objects
from bgr.robot.loader import load_robot
from bgr.scene import SceneSpec

STEPS_PER_CALL = 21     # physics steps per policy step (the env's 4 ms x 21)


def _timed(fn, seconds: float) -> tuple[int, float]:
    """Calls of `fn` in `seconds` of wall time (after one untimed call), and the time they took."""
    fn()
    t0, calls = time.perf_counter(), 0
    while True:
        fn()
        calls += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            return calls, elapsed


def bench(num_envs: int, seconds: float, device: str) -> dict:
    robot = load_robot("default")
    scene = SceneSpec(robot=robot, objects=tuple(default_objects()))
    t0 = time.perf_counter()
    try:
        backend = make_backend("mujoco_warp", scene, num_envs, device=device)
    except ValueError as exc:
        raise UsageError(f"--device {device}: {exc}") from None
    build_s = time.perf_counter() - t0
    home = np.tile(robot.home, (num_envs, 1))
    backend.reset(np.arange(num_envs), home, np.tile([0.5, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0], (num_envs, 1)))
    q_seq = np.repeat(home[:, None], STEPS_PER_CALL, axis=1)
    t1 = time.perf_counter()
    backend.step(q_seq, np.zeros_like(q_seq))        # first call: kernels compile and load
    first_call_s = time.perf_counter() - t1
    calls, elapsed = _timed(lambda: backend.step(q_seq, np.zeros_like(q_seq)), seconds)
    physics = calls * STEPS_PER_CALL * num_envs / elapsed
    faults = int(backend.faults().sum())

    env = GraspLiftEnv(backend, robot, num_envs=num_envs, seed=0)
    gen = torch.Generator().manual_seed(0)
    state = {"td": env.reset()}

    def one_step():
        td = state["td"]
        td["action"] = torch.rand(env.action_spec.shape, generator=gen) * 2 - 1
        state["td"] = env.step_and_maybe_reset(td)[1]

    env_calls, env_elapsed = _timed(one_step, seconds)
    env.close()
    return {"backend": "mujoco_warp", "device": backend.device, "gpu": torch.cuda.get_device_name(0)
            if torch.cuda.is_available() else "unknown (torch sees no CUDA)",
            "num_envs": num_envs, "seconds": seconds, "build_s": build_s, "first_call_s": first_call_s,
            "physics_steps_per_s": physics, "env_policy_steps_per_s": env_calls * num_envs / env_elapsed,
            "physics_faults_in_held_phase": faults, "machine": {"python": platform.python_version(),
                                                                "torch": torch.__version__}}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--seconds", type=float, default=20.0, help="length of each timed phase")
    p.add_argument("--device", default="cuda", help="Warp device; default: %(default)s")
    p.add_argument("--out", type=Path, default=None, help="write DIR/gpu_bench.json")
    ns = p.parse_args(argv)
    try:
        if ns.num_envs < 1 or ns.seconds <= 0:
            raise UsageError("--num-envs must be >= 1 and --seconds > 0")
        if not str(ns.device).startswith("cuda"):
            raise UsageError(f"--device {ns.device}: this script measures a CUDA device; on the CPU use `bgr bench "
                             "--backend mujoco_warp`")
        r = bench(ns.num_envs, ns.seconds, ns.device)
    except UsageError as exc:
        print(f"bgr: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(r, indent=2))
    if ns.out is not None:
        ns.out.mkdir(parents=True, exist_ok=True)
        print(f"wrote {atomic_write_json(ns.out / 'gpu_bench.json', r)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
