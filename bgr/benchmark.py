"""`bgr bench`: backend physics throughput against the engine's raw loop, and env policy steps/s;
`--scaling`: physics steps/s against the number of worlds, and the Ray collector's frames/s.

The env's physics share is measured directly (time inside backend.step over the loop's time) and as
the env's physics steps/s over the backend's rate of the same round, with the robot held still and
with it moving as in an episode (an engine whose solver stops early once converged, such as
Bullet's, steps a held robot several times faster than a moving one).

All figures come from one run on one machine, measured side by side, so their ratios are
meaningful where absolute numbers are not.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import time

import numpy as np
import torch

from bgr.backends import make_backend
from bgr.envs.grasp_lift import GraspLiftEnv
from bgr.learn.ppo import PPOConfig
from bgr.learn.train import TeacherRunConfig, build_trainer
from bgr.objects.library import default_objects
from bgr.robot.loader import load_robot
from bgr.scene import SceneSpec

STEPS_PER_CALL = 21


def _timed(fn, seconds: float, warmup: float = 0.25, clock=lambda: 0.0) -> tuple[int, float, float]:
    """Call fn() until `seconds` have passed, after `warmup` seconds of untimed calls.

    Returns (calls, elapsed, how far `clock()` advanced over the timed calls). The warm-up lets an
    idle virtual CPU (and the engine's worker threads) come up to speed.
    """
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < warmup:
        fn()
    calls, c0, t0 = 0, clock(), time.perf_counter()
    while True:
        fn()
        calls += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            return calls, elapsed, clock() - c0


class _HeldBackend:
    """A backend whose worlds hold the home posture over a resting object, stepped 21 steps a call."""

    def __init__(self, backend_name: str, scene: SceneSpec, num_envs: int, threads: int):
        self.backend = make_backend(backend_name, scene, num_envs, num_threads=threads)
        home = np.tile(scene.robot.home, (num_envs, 1))
        pose = np.tile([0.5, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0], (num_envs, 1))
        self.backend.reset(np.arange(num_envs), home, pose)
        self.q_seq = np.repeat(home[:, None], STEPS_PER_CALL, axis=1)
        self.qd_seq = np.zeros_like(self.q_seq)
        self.steps_per_call = STEPS_PER_CALL * num_envs

    def rate(self, seconds: float) -> float:
        """Physics steps/s summed over worlds."""
        calls, elapsed, _ = _timed(lambda: self.backend.step(self.q_seq, self.qd_seq), seconds)
        return calls * self.steps_per_call / elapsed


ARM_AMPLITUDE, ARM_HZ = 0.1, 0.5          # rad, Hz: the moving bench's arm swing about home


def moving_trajectory(robot, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """One period (T, nq) of joint targets and velocities at physics step dt: the hand closes and opens
    between its pre-grasp and closed postures (a cosine blend, at most v_max) while the arm swings
    ARM_AMPLITUDE about home at ARM_HZ; the period is a whole number of arm swings."""
    hand = robot.hand
    delta = (hand.pregrasp if hand.close is None else hand.close) - hand.pregrasp
    # The blend's peak joint speed is pi |delta| / period: at least 2 s, and slow enough for v_max.
    period = np.ceil(max(2.0, np.pi * np.abs(delta).max() / hand.v_max) * ARM_HZ) / ARM_HZ
    t = np.arange(int(round(period / dt))) * dt
    w_hand, w_arm = 2.0 * np.pi / period, 2.0 * np.pi * ARM_HZ
    q = np.tile(robot.home, (len(t), 1))
    qd = np.zeros_like(q)
    q[:, robot.hand_slice] = hand.pregrasp + 0.5 * (1.0 - np.cos(w_hand * t))[:, None] * delta
    qd[:, robot.hand_slice] = 0.5 * w_hand * np.sin(w_hand * t)[:, None] * delta
    q[:, robot.arm_slice] += ARM_AMPLITUDE * np.sin(w_arm * t)[:, None]
    qd[:, robot.arm_slice] = ARM_AMPLITUDE * w_arm * np.cos(w_arm * t)[:, None]
    return q, qd


class _MovingBackend(_HeldBackend):
    """The held backend's worlds with the robot moving as in an episode (`moving_trajectory`)."""

    def __init__(self, backend_name: str, scene: SceneSpec, num_envs: int, threads: int):
        super().__init__(backend_name, scene, num_envs, threads)
        self.trajectory, self.call, self.num_envs = moving_trajectory(scene.robot, scene.physics.dt), 0, num_envs

    def _next(self) -> tuple[np.ndarray, np.ndarray]:
        q, qd = self.trajectory
        k = (self.call * STEPS_PER_CALL + np.arange(STEPS_PER_CALL)) % len(q)
        self.call += 1
        return (np.broadcast_to(q[k], (self.num_envs, *q[k].shape)),
                np.broadcast_to(qd[k], (self.num_envs, *qd[k].shape)))

    def rate(self, seconds: float) -> float:
        calls, elapsed, _ = _timed(lambda: self.backend.step(*self._next()), seconds)
        return calls * self.steps_per_call / elapsed


class _PhysicsClock:
    """Adds up the wall time spent inside one backend's `step`: an env's physics time, measured directly."""

    def __init__(self, backend):
        self.seconds = 0.0
        self._step = backend.step
        backend.step = self._timed          # shadows the method on this instance only

    def _timed(self, q_cmd, qd_cmd) -> None:
        t0 = time.perf_counter()
        try:
            self._step(q_cmd, qd_cmd)
        finally:
            self.seconds += time.perf_counter() - t0


class _RandomActionEnv:
    """A GraspLiftEnv (default threads: all cores) under seeded random actions, its backend.step clocked."""

    def __init__(self, backend_name: str, robot, num_envs: int):
        self.env = GraspLiftEnv(backend_name, robot, num_envs=num_envs, seed=0)
        self.clock = _PhysicsClock(self.env.backend)
        self.gen = torch.Generator().manual_seed(0)
        self.td = self.env.reset()

    def _one_step(self) -> None:
        self.td["action"] = torch.rand(self.env.action_spec.shape, generator=self.gen) * 2 - 1
        self.td = self.env.step_and_maybe_reset(self.td)[1]

    def rate(self, seconds: float) -> tuple[float, float]:
        """Policy steps/s summed over worlds, and the fraction of that time spent inside backend.step."""
        calls, elapsed, physics = _timed(self._one_step, seconds, clock=lambda: self.clock.seconds)
        return calls * self.env.num_envs / elapsed, physics / elapsed

    def close(self) -> None:
        self.env.close()


def measure(backend_name: str, scene: SceneSpec, num_envs: int, env_sizes: tuple[int, ...], seconds: float,
            rounds: int) -> dict:
    """Raw loop, backend on 1 and on 2 threads, and the env at each size, in interleaved rounds; medians.

    Interleaving keeps slow drifts of a shared machine (other tenants, frequency changes) out of the
    ratios; each ratio is the median of its per-round ratios. An env's physics share is measured
    directly (time inside backend.step over loop time) and as its physics steps/s against the
    backend's two-thread rate of the same round (the held posture, no contacts).
    """
    raw_world = make_backend(backend_name, scene, 1, num_threads=1)
    one = _HeldBackend(backend_name, scene, num_envs, 1)
    two = _HeldBackend(backend_name, scene, num_envs, 2)
    moving = _MovingBackend(backend_name, scene, num_envs, 2)
    envs = {}
    nstep = max(200, int(2000 * seconds))
    samples = {"raw": [], "one": [], "two": [], "moving": [], **{f"env{n}": [] for n in env_sizes},
               **{f"env{n}_share": [] for n in env_sizes}}
    try:
        for n in env_sizes:
            envs[n] = _RandomActionEnv(backend_name, scene.robot, n)
        raw_world.raw_step_rate(200)          # warm-up
        for _ in range(rounds):
            samples["raw"].append(raw_world.raw_step_rate(nstep))
            samples["one"].append(one.rate(seconds))
            samples["two"].append(two.rate(seconds))
            samples["moving"].append(moving.rate(seconds))
            for n, env in envs.items():
                rate, share = env.rate(seconds)
                samples[f"env{n}"].append(rate)
                samples[f"env{n}_share"].append(share)
    finally:
        for b in (raw_world, one.backend, two.backend, moving.backend, *envs.values()):
            b.close()
    r = {k: np.asarray(v) for k, v in samples.items()}
    med = lambda x: float(np.median(x))  # noqa: E731
    env = [{"num_envs": n, "policy_steps_per_s": med(r[f"env{n}"]), "physics_share": med(r[f"env{n}_share"]),
            "physics_share_vs_backend": med(r[f"env{n}"] * STEPS_PER_CALL / r["two"]),
            "physics_share_vs_moving_backend": med(r[f"env{n}"] * STEPS_PER_CALL / r["moving"])} for n in env_sizes]
    return {
        "raw_steps_per_s": med(r["raw"]),
        "backend_steps_per_s": med(r["one"]),
        "backend_two_core_steps_per_s": med(r["two"]),
        "ratio_vs_raw": med(r["one"] / r["raw"]),
        "two_core_speedup": med(r["two"] / r["one"]),
        "backend_moving_steps_per_s": med(r["moving"]),
        "moving_vs_held": med(r["moving"] / r["two"]),
        "env": env,
        "env_policy_steps_per_s": env[0]["policy_steps_per_s"],
        "rounds": {k: v.tolist() for k, v in r.items()},
    }


TRAINING_NUM_ENVS = 64    # the env batch of `bgr train`, benchmarked beside --num-envs


def run_bench(backend_name: str, robot="default", num_envs: int = 32, seconds: float = 1.0, rounds: int = 5,
              asset_dir=None) -> dict:
    spec = load_robot(robot, asset_dir=asset_dir)
    scene = SceneSpec(robot=spec, objects=default_objects()[:1])
    sizes = tuple(dict.fromkeys((num_envs, TRAINING_NUM_ENVS)))
    return {
        "backend": backend_name,
        "robot": spec.name,
        "num_envs": num_envs,
        **measure(backend_name, scene, num_envs, sizes, seconds, rounds),
        "physics_steps_per_policy_step": STEPS_PER_CALL,
        "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                    "python": platform.python_version(), "torch": torch.__version__},
    }


def format_bench(r: dict) -> str:
    return "\n".join([
        f"bench: {r['backend']} / {r['robot']}, {r['num_envs']} worlds, {r['machine']['cpus']} CPUs, "
        f"medians of {len(r['rounds']['raw'])} interleaved rounds",
        f"  raw engine loop (1 world, 1 thread)   {r['raw_steps_per_s']:>10.0f} physics steps/s",
        f"  backend, 1 thread                     {r['backend_steps_per_s']:>10.0f} physics steps/s"
        f"   ({r['ratio_vs_raw']:.2f}x raw)",
        f"  backend, 2 threads                    {r['backend_two_core_steps_per_s']:>10.0f} physics steps/s"
        f"   ({r['two_core_speedup']:.2f}x one thread)",
        f"  backend, 2 threads, robot moving      {r['backend_moving_steps_per_s']:>10.0f} physics steps/s"
        f"   ({r['moving_vs_held']:.2f}x held)",
        *(f"  GraspLiftEnv, {e['num_envs']:>3} worlds, 2 threads   {e['policy_steps_per_s']:>10.0f} policy steps/s"
          f"   (physics {e['physics_share']:.0%} of the time; of the backend's 2-thread rate: "
          f"{e['physics_share_vs_backend']:.0%} held, {e['physics_share_vs_moving_backend']:.0%} moving)"
          for e in r["env"]),
    ])


SCALING_WORLDS = (1, 4, 16, 64, 256, 1024)


def measure_scaling(backend_name: str, scene: SceneSpec, worlds: tuple[int, ...], threads: int, seconds: float,
                    rounds: int) -> list[dict]:
    """Physics steps/s of the backend at each world count (held posture, `threads` threads), in interleaved
    rounds; medians. Any engine that `make_backend` knows by name can be measured."""
    backends, samples = {}, {n: [] for n in worlds}
    try:
        for n in worlds:
            backends[n] = _HeldBackend(backend_name, scene, n, threads)
        for _ in range(rounds):
            for n, held in backends.items():
                samples[n].append(held.rate(seconds))
    finally:
        for held in backends.values():
            held.backend.close()
    return [{"num_envs": n, "physics_steps_per_s": float(np.median(samples[n])),
             "per_world_steps_per_s": float(np.median(samples[n])) / n, "rounds": samples[n]} for n in worlds]


def measure_collectors(backend_name: str, robot: str, num_envs: int, workers: tuple[int, ...], steps: int,
                       rounds: int, address: str = "local", asset_dir=None) -> list[dict]:
    """Frames/s of the teacher's collector (policy inference included, as in `bgr train`): in this process
    on two physics threads, and on Ray with each number of `workers` (one physics thread each, the
    worlds split among them); one batch of `steps` steps per collector and round, interleaved; medians."""
    import ray      # the optional extra: imported only when the Ray collector is measured

    base = TeacherRunConfig(backend=backend_name, robot=robot, asset_dir=asset_dir, num_envs=num_envs, threads=2,
                            torch_threads=1, ppo=PPOConfig(steps_per_env=steps))
    configs = {"local": base, **{f"ray{k}": dataclasses.replace(base, collector="ray", workers=k, threads=1)
                                 for k in workers}}
    started = address == "local" and not ray.is_initialized()
    if started:     # one Ray for every collector of the benchmark: they collect in turn, never at once
        ray.init(address="local", num_cpus=sum(workers), include_dashboard=False, log_to_driver=False)
    trainers, samples = {}, {name: [] for name in configs}
    try:
        for name, cfg in configs.items():
            trainers[name] = build_trainer(cfg, address)
            trainers[name].rollout.collect()               # warm-up: starts the workers, resets the worlds
        for _ in range(rounds):
            for name, trainer in trainers.items():
                t0 = time.perf_counter()
                batch = trainer.rollout.collect()
                samples[name].append(batch.numel() / (time.perf_counter() - t0))
    finally:
        for trainer in trainers.values():
            trainer.close()
        if started:
            ray.shutdown()
    local = np.asarray(samples["local"])
    return [{"collector": name, "workers": cfg.workers, "num_envs": num_envs,
             "frames_per_s": float(np.median(samples[name])),
             "vs_local": float(np.median(np.asarray(samples[name]) / local)), "rounds": samples[name]}
            for name, cfg in configs.items()]


def run_scaling(backend_name: str, robot="default", worlds: tuple[int, ...] = SCALING_WORLDS, threads: int = 2,
                seconds: float = 1.0, rounds: int = 3, ray_workers: tuple[int, ...] = (), ray_num_envs: int = 64,
                ray_steps: int = 16, address: str = "local", asset_dir=None) -> dict:
    """`bgr bench --scaling`: physics steps/s against the number of worlds, and the Ray collector's frames/s."""
    spec = load_robot(robot, asset_dir=asset_dir)
    scene = SceneSpec(robot=spec, objects=default_objects()[:1])
    out = {"backend": backend_name, "robot": spec.name, "threads": threads,
           "scaling": measure_scaling(backend_name, scene, tuple(worlds), threads, seconds, rounds),
           "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                       "python": platform.python_version(), "torch": torch.__version__}}
    if ray_workers:
        out["collectors"] = measure_collectors(backend_name, robot, ray_num_envs, tuple(ray_workers), ray_steps,
                                               rounds, address, asset_dir)
    return out


def format_scaling(r: dict) -> str:
    lines = [f"bench --scaling: {r['backend']} / {r['robot']}, {r['threads']} physics threads, "
             f"{r['machine']['cpus']} CPUs, medians of {len(r['scaling'][0]['rounds'])} interleaved rounds",
             *(f"  {s['num_envs']:>5} worlds   {s['physics_steps_per_s']:>10.0f} physics steps/s"
               f"   ({s['per_world_steps_per_s']:.0f} per world)" for s in r["scaling"])]
    for c in r.get("collectors", []):
        who = "local collector, 2 threads  " if c["collector"] == "local" else \
            f"Ray collector, {c['workers']} worker{'s' if c['workers'] > 1 else ' '}   "
        lines.append(f"  {who}{c['num_envs']} worlds   {c['frames_per_s']:>8.0f} frames/s"
                     f"   ({c['vs_local']:.2f}x local)")
    return "\n".join(lines)
