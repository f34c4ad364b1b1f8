"""Run the evaluation protocol for a policy on any backend and report the paper's figures."""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from bgr.envs.grasp_lift import GraspLiftEnv
from bgr.hand.scripted import ScriptedClosure
from bgr.io import atomic_write_json
from bgr.objects.library import default_objects
from bgr.robot.loader import load_robot
from bgr.robot.spec import RobotSpec
from bgr.tasks.evaluation import EpisodeTracker, EvalProtocol, format_table, protocol_dict, summarize
from bgr.tasks.grasp_lift import GraspLiftConfig, Randomization

# The scripted baseline lifts this long after engaging: the closing command reaches the closed
# posture ~0.7 s after engaging (Eq. 4, 2.5 rad/s), the servos then saturate; 1.0-2.5 s gave the
# same success, longer only delays the hold.
SCRIPTED_LIFT_DELAY_S = 1.5


def evaluation_config(protocol: EvalProtocol) -> GraspLiftConfig:
    """The training task with the protocol's window, nominal objects and random object yaw."""
    r = replace(Randomization.none(), object_yaw=(-np.pi, np.pi))
    return replace(GraspLiftConfig(), episode_s=protocol.window_s, randomization=r)


def scripted_policy(env: GraspLiftEnv) -> ScriptedClosure:
    """The scripted-closure baseline for the robot of `env` (needs `hand.close` in its YAML)."""
    hand = env.robot.hand
    if hand.close is None:
        raise ValueError(f"{env.robot.source}: field 'hand.close' (the scripted closure posture) is required "
                         "for --policy scripted")
    return ScriptedClosure(hand.close, hand.group.lower, hand.group.upper, env.num_envs)


def run_episodes(env: GraspLiftEnv, policy, protocol: EvalProtocol, progress: bool = False) -> list:
    """Run one episode in every world of `env` (a fresh reset) and return their outcomes."""
    tracker = EpisodeTracker(env.num_envs, protocol, env.policy_dt)
    td = env.reset()
    names = [env.scene.objects[i].name for i in env.object_index]
    steps = env.max_steps
    for k in range(steps):
        td = env.step(policy(td))["next"]
        tracker.update((k + 1) * env.policy_dt, td["object_position"].numpy().astype(np.float64),
                       td["goal_position"].numpy().astype(np.float64), env.episode.z_rest,
                       td["lifting"].reshape(-1).numpy(), td["physics_fault"].reshape(-1).numpy(),
                       td["terminated"].reshape(-1).numpy())
        if progress and (k + 1) % max(1, steps // 10) == 0:
            print(f"  t = {(k + 1) * env.policy_dt:5.1f} s: {int(tracker.succeeded.sum())}/{env.num_envs} held",
                  file=sys.stderr, flush=True)
        if np.all(tracker.finished):
            break
    return tracker.outcomes(names)


def evaluate(backend: str, robot: str | RobotSpec = "default", policy: str = "scripted", episodes: int = 50,
             seed: int = 0, num_envs: int = 0, threads: int = 0, asset_dir=None,
             protocol: EvalProtocol = EvalProtocol(), progress: bool = False) -> dict:
    """Evaluate `policy` for `episodes` episodes; episode e uses object e mod K of the object set."""
    if episodes < 1:
        raise ValueError(f"episodes: expected a positive integer, got {episodes}")
    spec = robot if isinstance(robot, RobotSpec) else load_robot(robot, asset_dir=asset_dir)
    objects = default_objects()
    n = num_envs or min(episodes, 64)
    cfg = evaluation_config(protocol)
    common = dict(num_envs=n, seed=seed, num_threads=threads, object_sequence=np.arange(episodes) % len(objects))
    provenance = {}
    if policy == "scripted":
        # The paper's scripted baseline: fixed closure, timer lift, no synergy prior.
        env = GraspLiftEnv(backend, spec, objects, config=cfg, arm="timer", lift_delay=SCRIPTED_LIFT_DELAY_S,
                           synergy=None, **common)
        pol = scripted_policy(env)
    else:
        from bgr.learn.checkpoint import file_sha256
        from bgr.learn.policies import resolve_policy

        learned = resolve_policy(policy, spec)
        env = GraspLiftEnv(backend, spec, objects, config=replace(cfg, beta=learned.beta), arm="training",
                           synergy=learned.synergy, **common)
        pol = learned.attach(env)
        provenance = {"checkpoint": learned.source, "checkpoint_sha256": file_sha256(learned.source)}
    env.set_seed(seed)
    outcomes: list = []
    t0 = time.perf_counter()
    try:
        while len(outcomes) < episodes:
            batch = run_episodes(env, pol, protocol, progress)
            outcomes += batch[: episodes - len(outcomes)]
            if progress:
                print(f"{len(outcomes)}/{episodes} episodes ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    finally:
        env.close()
    summary = summarize(outcomes)
    summary.update(backend=backend, policy=policy, robot=spec.name, seed=seed, protocol=protocol_dict(protocol),
                   **provenance,
                   wall_time_s=time.perf_counter() - t0,
                   outcomes=[o.__dict__ for o in outcomes])
    return summary


def run_eval_cli(args) -> int:
    summary = evaluate(args.backend, args.robot, args.policy, args.episodes, args.seed, args.num_envs,
                       args.threads, args.asset_dir, progress=True)
    print(format_table(summary, f"{summary['policy']} on {summary['backend']} / {summary['robot']} "
                                f"(seed {summary['seed']})"))
    if args.out is not None:
        path = atomic_write_json(Path(args.out) / "results.json", summary)
        print(f"wrote {path}")
    return 0
