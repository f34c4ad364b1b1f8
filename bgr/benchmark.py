"""`bgr bench`: backend physics throughput against the engine's raw loop, and env policy steps/s.

All figures come from one run on one machine, measured side by side, so their ratios are
meaningful where absolute numbers are not.
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

import numpy as np
import torch

from bgr.backends import make_backend
from bgr.io import atomic_write_json
from bgr.objects.library import default_objects
from bgr.robot.loader import load_robot
from bgr.scene import SceneSpec

STEPS_PER_CALL = 21


def _timed(fn, seconds: float) -> tuple[int, float]:
    """Call fn() until `seconds` have passed (after one warm-up call); return (calls, elapsed)."""
    fn()
    calls, t0 = 0, time.perf_counter()
    while True:
        fn()
        calls += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            return calls, elapsed


def backend_step_rate(backend_name: str, scene: SceneSpec, num_envs: int, threads: int, seconds: float) -> float:
    """Physics steps/s summed over worlds: every world holds its home posture over a resting object."""
    with make_backend(backend_name, scene, num_envs, num_threads=threads) as be:
        ids = np.arange(num_envs)
        pose = np.tile([0.5, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0], (num_envs, 1))
        be.reset(ids, np.tile(scene.robot.home, (num_envs, 1)), pose)
        home = np.tile(scene.robot.home, (num_envs, 1))
        q_seq = np.repeat(home[:, None], STEPS_PER_CALL, axis=1)
        qd_seq = np.zeros_like(q_seq)
        calls, elapsed = _timed(lambda: be.step(q_seq, qd_seq), seconds)
        return calls * STEPS_PER_CALL * num_envs / elapsed


def raw_step_rate(backend_name: str, scene: SceneSpec, seconds: float) -> float:
    """The engine's own loop on one world of the same scene (see Backend.raw_step_rate)."""
    with make_backend(backend_name, scene, 1, num_threads=1) as be:
        nstep = max(200, int(2000 * seconds))
        be.raw_step_rate(min(nstep, 500))            # warm-up
        return be.raw_step_rate(nstep)


def env_policy_step_rate(backend_name: str, robot, num_envs: int, seconds: float) -> float:
    """Policy steps/s of the full GraspLiftEnv (21 physics steps each) under random actions."""
    from bgr.envs.grasp_lift import GraspLiftEnv

    env = GraspLiftEnv(backend_name, robot, num_envs=num_envs, seed=0)
    try:
        td = env.reset()
        gen = torch.Generator().manual_seed(0)

        def one_step():
            nonlocal td
            td["action"] = torch.rand(env.action_spec.shape, generator=gen) * 2 - 1
            td = env.step_and_maybe_reset(td)[1]

        calls, elapsed = _timed(one_step, seconds)
        return calls * num_envs / elapsed
    finally:
        env.close()


def run_bench(backend_name: str, robot="default", num_envs: int = 32, seconds: float = 3.0,
              asset_dir=None) -> dict:
    spec = load_robot(robot, asset_dir=asset_dir)
    scene = SceneSpec(robot=spec, objects=default_objects()[:1])
    raw = raw_step_rate(backend_name, scene, seconds)
    one = backend_step_rate(backend_name, scene, num_envs, 1, seconds)
    two = backend_step_rate(backend_name, scene, num_envs, 2, seconds)
    env_rate = env_policy_step_rate(backend_name, spec, num_envs, seconds)
    return {
        "backend": backend_name,
        "robot": spec.name,
        "num_envs": num_envs,
        "raw_steps_per_s": raw,
        "backend_steps_per_s": one,
        "backend_two_core_steps_per_s": two,
        "ratio_vs_raw": one / raw,
        "two_core_speedup": two / one,
        "env_policy_steps_per_s": env_rate,
        "physics_steps_per_policy_step": STEPS_PER_CALL,
        "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                    "python": platform.python_version(), "torch": torch.__version__},
    }


def format_bench(r: dict) -> str:
    return "\n".join([
        f"bench: {r['backend']} / {r['robot']}, {r['num_envs']} worlds, {r['machine']['cpus']} CPUs",
        f"  raw engine loop (1 world, 1 thread)   {r['raw_steps_per_s']:>10.0f} physics steps/s",
        f"  backend, 1 thread                     {r['backend_steps_per_s']:>10.0f} physics steps/s"
        f"   ({r['ratio_vs_raw']:.2f}x raw)",
        f"  backend, 2 threads                    {r['backend_two_core_steps_per_s']:>10.0f} physics steps/s"
        f"   ({r['two_core_speedup']:.2f}x one thread)",
        f"  GraspLiftEnv, 2 threads               {r['env_policy_steps_per_s']:>10.0f} policy steps/s",
    ])


def run_bench_cli(args) -> int:
    result = run_bench(args.backend, args.robot, args.num_envs, args.seconds, args.asset_dir)
    print(format_bench(result))
    if args.out is not None:
        print(f"wrote {atomic_write_json(Path(args.out) / 'bench.json', result)}")
    return 0
