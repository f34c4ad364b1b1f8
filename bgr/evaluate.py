"""Run an evaluation protocol (static, dynamic, workspace) for a policy on any backend and summarise it.

Episodes stream through the worlds of an env: a world whose episode is decided (held 2 s, physics
fault, object off the table, or 30 s window over) starts the next planned episode at once. Every
episode draws its object pose and randomisation from its own generator (`bgr.tasks.grasp_lift.protocols.
episode_rng(seed, e)`) and physics worlds are independent, so the same command gives the same
numbers, and an episode's draw does not depend on --num-envs (the scripted baseline's outcomes do
not either; a learned policy's batched forward pass may differ in the last bits between batch sizes).
Large object sets run in chunks: one env per run of consecutive episodes that use at most
`max_objects` distinct objects, its scene holding only those.
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch

import bgr
from bgr.arm_eval import ArmEval, ArmMonitors, arm_figures
from bgr.envs.grasp_lift import GraspLiftEnv
from bgr.errors import UsageError
from bgr.hand.scripted import ScriptedClosure
from bgr.learn.checkpoint import file_sha256
from bgr.learn.policies import resolve_policy
from bgr.metrics.correlation import rho_summary
from bgr.metrics.recorder import QualityRecorder
from bgr.objects.library import object_set
from bgr.objects.mesh import object_extent
from bgr.objects.spec import ObjectSpec
from bgr.provenance import report_path
from bgr.robot.loader import load_robot
from bgr.robot.spec import RobotSpec
from bgr.tasks.grasp_lift import GraspLiftConfig, evaluation_config, with_workspace
from bgr.tasks.grasp_lift.evaluation import EpisodeOutcome, EpisodeTracker, EvalProtocol, protocol_dict, summarize
from bgr.tasks.grasp_lift.protocols import (TASKS, DynamicProtocol, EpisodePlan, WorkspaceGrid, chunks, draw_move,
                                            dynamic_objects, episode_rng, planned_draw, static_plan, workspace_figures,
                                            workspace_plan)
from bgr.tasks.perturbations import Perturbation

# The scripted baseline lifts this long after engaging: the closing command reaches the closed
# posture ~0.7 s after engaging (Eq. 4, 2.5 rad/s), the servos then saturate; 1.0-2.5 s gave the
# same success, longer only delays the hold.
SCRIPTED_LIFT_DELAY_S = 1.5
# The paper's "without grasp-score feedback" baseline: the learned hand, the arm lifting 5 s after engaging.
TIMER_LIFT_DELAY_S = 5.0
MAX_OBJECTS_PER_ENV = 128     # distinct objects in one env's scene (large sets run in chunks)
# Default worlds per env. Episodes stream through the worlds, but the last ones to finish keep every
# world stepping (a failure runs the whole 30 s window): fewer worlds shorten that tail, and above
# ~32 worlds MuJoCo on 2 cores gains little throughput per world.
DEFAULT_NUM_ENVS = 32
ARMS = (None, "timer")
SEEDING = "episode e draws from numpy default_rng([seed, e, 0]); its dynamic move from default_rng([seed, e, 1])"


def scripted_policy(env: GraspLiftEnv) -> ScriptedClosure:
    """The scripted-closure baseline for the robot of `env` (needs `hand.close` in its YAML)."""
    hand = env.robot.hand
    if hand.close is None:
        raise UsageError(f"{env.robot.source}: field 'hand.close' (the scripted closure posture) is required "
                         "for --policy scripted")
    return ScriptedClosure(hand.close, hand.group.lower, hand.group.upper, env.num_envs)


def resolve_objects(objects) -> tuple[str, tuple[ObjectSpec, ...]]:
    """(label for reports, object tuple) of a set name, a folder, or a tuple of ObjectSpec."""
    if isinstance(objects, (str, Path)):
        specs = object_set(str(objects))
        return str(objects), tuple(specs)
    specs = tuple(objects)
    if not specs or not all(isinstance(o, ObjectSpec) for o in specs):
        raise TypeError("objects: expected a set name, a folder, or a non-empty tuple of ObjectSpec")
    return f"custom ({len(specs)} objects)", specs


@dataclass
class Method:
    """How to build an env and a policy for one evaluated method."""

    env_kwargs: dict
    config: GraspLiftConfig
    make_policy: object              # env -> callable td -> td
    provenance: dict


def make_method(policy: str, spec: RobotSpec, cfg: GraspLiftConfig, arm: str | None) -> Method:
    """The env arguments, task config and policy of `policy` ("scripted", "student", "teacher", a file) with `arm`."""
    if arm not in ARMS:
        raise ValueError(f"arm: expected None (the method's own arm) or 'timer' (lift 5 s after engaging), got {arm!r}")
    if policy == "scripted":
        # The paper's scripted baseline: fixed closure, timer lift, no synergy prior.
        delay = SCRIPTED_LIFT_DELAY_S if arm is None else TIMER_LIFT_DELAY_S
        return Method(dict(arm="timer", lift_delay=delay, synergy=None), cfg, scripted_policy, {})

    learned = resolve_policy(policy, spec)
    kwargs = dict(arm="training", synergy=learned.synergy) if arm is None else \
        dict(arm="timer", lift_delay=TIMER_LIFT_DELAY_S, synergy=learned.synergy)
    return Method(kwargs, learned.task_config(cfg), learned.attach,
                  {"checkpoint": report_path(learned.source), "checkpoint_sha256": file_sha256(learned.source)})


class Progress:
    """Episodes done, elapsed time and ETA on stderr, at most every `period` seconds."""

    def __init__(self, total: int, label: str, enabled: bool, period: float = 10.0):
        self.total, self.label, self.enabled, self.period = total, label, enabled, period
        self.t0 = time.perf_counter()
        self.last = -np.inf

    def update(self, done: int, force: bool = False) -> None:
        now = time.perf_counter()
        if not self.enabled or (not force and now - self.last < self.period):
            return
        self.last = now
        el = now - self.t0
        eta = el / done * (self.total - done) if done else float("nan")
        eta_s = "?" if not np.isfinite(eta) else f"{eta:.0f} s"
        print(f"[{self.label}] {done}/{self.total} episodes, {el:.0f} s elapsed, ETA {eta_s}",
              file=sys.stderr, flush=True)


def _run_chunk(env: GraspLiftEnv, policy, plan: EpisodePlan, rows: np.ndarray, local: dict, names: list[str],
               cfg: GraspLiftConfig, seed: int, protocol: EvalProtocol, dynamic: DynamicProtocol | None,
               recorder, progress: Progress, done_before: int,
               monitors: ArmMonitors | None = None) -> tuple[list[dict], int]:
    """Stream plan rows `rows` through the worlds of `env`: one outcome dict per row (row order), world steps run.

    `monitors` (arm-module evaluations) record their figures per episode and, for modules with a goal
    of their own (pick-and-place, lightbulb), decide when an episode ends instead of the protocol.
    """
    N, dt = env.num_envs, env.policy_dt
    queue = list(rows.tolist())
    world_row = np.full(N, -1)
    start_step = np.zeros(N, dtype=np.int64)
    tracker = EpisodeTracker(N, protocol, dt)
    extras: dict[int, dict] = {}
    results: dict[int, dict] = {}
    move_xy = np.zeros((N, 2))
    move_step = None if dynamic is None else int(round(dynamic.move_at_s / dt))
    loop = 0

    def assign(ids: np.ndarray) -> None:
        draws = []
        for i in ids:
            r = queue.pop(0)
            world_row[i] = r
            draws.append(planned_draw(plan, r, cfg, seed, len(env.scene.objects), local[int(plan.object_index[r])]))
        env.plan_episodes(ids, draws)

    def started(ids: np.ndarray) -> None:
        tracker.reset(ids)
        start_step[ids] = loop
        for i in ids:
            r = int(world_row[i])
            extras[r] = {}
            if dynamic is not None:
                xy0 = env.episode.object_estimate[i, :2].copy()
                move_xy[i] = draw_move(episode_rng(seed, plan.draw_key[r], 1), xy0, cfg.spawn_x, cfg.spawn_y,
                                       dynamic.min_move)
                extras[r].update(spawn_xy=xy0.tolist(), moved_to=move_xy[i].tolist())
        if monitors is not None:
            monitors.started(ids, [int(plan.draw_key[int(world_row[i])]) for i in ids], cfg)

    first = np.arange(min(N, len(queue)))
    assign(first)
    if len(first) < N:
        raise RuntimeError(f"_run_chunk: {len(rows)} episodes for {N} worlds (build the env with fewer worlds)")
    td = env.reset()
    started(first)
    while (world_row >= 0).any():
        active = world_row >= 0
        if dynamic is not None:
            due = np.flatnonzero(active & (env.episode.steps == move_step))
            if len(due):
                engaged = td["engage"].reshape(-1).numpy()
                for i in due:
                    extras[int(world_row[i])]["engaged_before_move"] = bool(engaged[i])
                env.move_objects(due, move_xy[due])
        td = env.step(policy(td))["next"]
        loop += 1
        if recorder is not None:
            recorder.update(td, active=active)   # idle worlds (chunk tail) are not measured
        if monitors is not None:
            monitors.update(td, active)
        fault = td["physics_fault"].reshape(-1).numpy()
        coverage = td.get(("reward_terms", "coverage"), None)     # > 0 while an inner hand link touches the object
        tracker.update(env.episode.steps * dt, td["object_position"].numpy().astype(np.float64),
                       td["goal_position"].numpy().astype(np.float64), env.episode.z_rest,
                       td["lifting"].reshape(-1).numpy(), fault, td["terminated"].reshape(-1).numpy() & ~fault,
                       engage=td["engage"].reshape(-1).numpy(),
                       touching=None if coverage is None else coverage.reshape(-1).numpy() > 0)
        finished = tracker.finished
        if monitors is not None and monitors.decides:   # the module's goal ends it; so does a fault or a fall
            finished = monitors.finished | tracker.fault | tracker.ended
        decided = np.flatnonzero(active & (finished | (env.episode.steps >= env.max_steps)))
        for i in decided:
            r = int(world_row[i])
            o = tracker.outcome(int(i), names[int(plan.object_index[r])], episode=r, cell=int(plan.cell[r])).__dict__
            o["regrasps"] = max(o["attempts"] - 1, 0)
            o["steps"] = int(env.episode.steps[i])
            if o["physics_fault"]:
                o["fault_reason"] = env.fault_reason(int(i))
            o.update(extras.pop(r))
            if monitors is not None:
                o.update(monitors.record(int(i), o["success"]))
            if recorder is not None:
                o["_trace"] = (int(i), int(start_step[i]), loop)
            results[r] = o
            world_row[i] = -1
        if len(decided):
            progress.update(done_before + len(results))
            refill = decided[: len(queue)]
            if len(refill):
                assign(refill)
                mask = torch.zeros(N, 1, dtype=torch.bool)
                mask[torch.as_tensor(refill)] = True
                fresh = env.reset(td.empty().set("_reset", mask))
                idx = torch.as_tensor(refill)
                td = td.clone()
                for k in fresh.keys(include_nested=True, leaves_only=True):   # torchrl zeroes the other worlds
                    td[k][idx] = fresh[k][idx]
                started(refill)
    if recorder is not None:
        traces = recorder.traces()
        for o in results.values():
            i, a, b = o.pop("_trace")
            o["_quality"] = {k: np.asarray(v)[a:b] for k, v in traces[i].items()}
    return [results[r] for r in rows.tolist()], loop * N


def evaluate(backend: str, robot: str | RobotSpec = "default", policy: str = "scripted", episodes: int = 50,
             seed: int = 0, num_envs: int = 0, threads: int = 0, asset_dir=None,
             protocol: EvalProtocol = EvalProtocol(), progress: bool = False, *, objects="default",
             arm: str | None = None, perturbation: Perturbation = Perturbation(), task: str = "static",
             record_quality: bool = False, dynamic: DynamicProtocol = DynamicProtocol(),
             grid: WorkspaceGrid | None = None, max_objects: int = MAX_OBJECTS_PER_ENV,
             quality_sink: list | None = None, arm_controller: str = "dls", scene: str = "table",
             smooth_arm: bool | None = None) -> dict:
    """Evaluate `policy` with protocol `task`; returns the summary dict (see docs/evaluation.md).

    static: `episodes` episodes, episode e grasps object e mod K of the set. dynamic: `episodes`
    episodes over the set's `dynamic.num_objects` most nearly spherical objects, each moved at
    `dynamic.move_at_s`. workspace: `episodes` episodes in every cell of `grid` (default 7 x 7).
    With `record_quality`, `quality_sink` (a list) receives the per-episode score/epsilon traces and
    success flags as one (traces, successes) pair, for figures (`bgr analyze-score`).

    Arm modules (bgr.arm_eval): `arm` None is the method's own arm (the training FSM for learned
    policies) with nothing new recorded; "fsm", "timer", "pick-place", "track" or "lightbulb" run
    that module with `arm_controller` ("dls" | "qp") on `scene` ("table" | "obstacles" | "bulb"),
    Ruckig-smoothed where `smooth_arm` says (None: the deployment modules only), and add per
    episode task_success, peak arm jerk and robot-obstacle contacts, with their figures under "arm_eval".
    """
    if task not in TASKS:
        raise ValueError(f"task: expected one of {TASKS}, got {task!r}")
    if episodes < 1:
        raise UsageError(f"episodes: expected a positive integer, got {episodes}")
    if not isinstance(perturbation, Perturbation):
        raise TypeError(f"perturbation: expected a bgr.tasks.perturbations.Perturbation, got {type(perturbation).__name__}")
    spec = robot if isinstance(robot, RobotSpec) else load_robot(robot, asset_dir=asset_dir)
    setup = None if arm is None and (arm_controller, scene, smooth_arm) == ("dls", "table", None) else \
        ArmEval("fsm" if arm is None else arm, arm_controller, scene, smooth_arm)
    if setup is not None and setup.choice.objects is not None:
        objects = setup.choice.objects
    label, specs = resolve_objects(objects)
    if setup is not None and setup.choice.objects is not None:
        label = setup.scene
    method = make_method(policy, spec, with_workspace(evaluation_config(protocol), spec.workspace), "timer" if arm == "timer" else None)
    cfg = method.config
    if task == "dynamic":
        specs = dynamic_objects(label, specs, dynamic.num_objects)
    grid = grid or WorkspaceGrid()
    plan = (workspace_plan(grid, episodes, len(specs)) if task == "workspace"
            else static_plan(episodes, len(specs), cfg.spawn_x, cfg.spawn_y))
    env_kwargs = dict(method.env_kwargs, perturbation=perturbation)
    sources: list = []
    if setup is not None:
        env_kwargs["deployment"] = setup.deployment
        factory = setup.arm_factory(sources)
        if factory is not None:
            env_kwargs["arm"] = factory
    n = num_envs or min(len(plan), DEFAULT_NUM_ENVS)
    names = [o.name for o in specs]
    bar = Progress(len(plan), f"{policy} {task}", progress)
    outcomes: list[dict] = []
    world_steps = 0
    t0 = time.perf_counter()
    for rows in chunks(plan, max_objects):
        used = sorted(set(plan.object_index[rows].tolist()))
        local = {k: j for j, k in enumerate(used)}
        env = GraspLiftEnv(backend, spec, tuple(specs[k] for k in used), num_envs=min(n, len(rows)), config=cfg,
                         seed=seed, num_threads=threads, **env_kwargs)
        try:
            env.set_seed(seed + int(rows[0]))     # the env's own stream (disturbances, encoder noise) per chunk
            recorder = None
            if record_quality:
                recorder = QualityRecorder(env)
            monitors = None if setup is None else ArmMonitors(env, setup, seed, sources)
            done, steps = _run_chunk(env, method.make_policy(env), plan, rows, local, names, cfg, seed, protocol,
                                     dynamic if task == "dynamic" else None, recorder, bar, len(outcomes), monitors)
            outcomes += done
            world_steps += steps
        finally:
            env.close()
    bar.update(len(outcomes), force=True)
    return _summary(outcomes, task=task, backend=backend, policy=policy, spec=spec, seed=seed, protocol=protocol,
                    label=label, specs=specs, arm=arm, perturbation=perturbation, method=method, cfg=cfg,
                    grid=grid, dynamic=dynamic, num_envs=n, wall=time.perf_counter() - t0,
                    record_quality=record_quality, world_steps=world_steps, quality_sink=quality_sink,
                    setup=setup)


def _summary(outcomes: list[dict], *, task, backend, policy, spec, seed, protocol, label, specs, arm, perturbation,
             method, cfg, grid, dynamic, num_envs, wall, record_quality, world_steps, quality_sink=None,
             setup: ArmEval | None = None) -> dict:
    """The summary dict: the protocol's figures, then provenance, then every episode's outcome."""
    quality = [o.pop("_quality", None) for o in outcomes]
    core = [EpisodeOutcome(**{f.name: o[f.name] for f in fields(EpisodeOutcome)}) for o in outcomes]
    summary = summarize(core)
    for spec_ in specs:                   # size (largest side first) and mass next to each object's figures
        if spec_.name in summary["per_object"]:
            summary["per_object"][spec_.name].update(
                size_cm=sorted(np.round(100 * object_extent(spec_), 1).tolist(), reverse=True),
                mass_kg=round(float(spec_.mass), 3))
    summary.update(backend=backend, policy=policy, robot=spec.name, seed=seed, protocol=protocol_dict(protocol),
                   **method.provenance, objects=label, object_count=len(specs), arm=arm or "own",
                   perturbation=asdict(perturbation), task=task, bgr_version=bgr.__version__,
                   num_envs=num_envs, seeding=SEEDING, wall_time_s=wall, world_steps=world_steps,
                   episode_steps=sum(o["steps"] for o in outcomes),
                   training_box={"x": list(cfg.spawn_x), "y": list(cfg.spawn_y)})
    if task == "dynamic":
        moves = [np.linalg.norm(np.subtract(o["moved_to"], o["spawn_xy"])) for o in outcomes]
        summary["dynamic"] = {**asdict(dynamic), "objects": [o.name for o in specs],
                              "engaged_before_move": sum(bool(o.get("engaged_before_move")) for o in outcomes),
                              "not_moved": sum("engaged_before_move" not in o for o in outcomes),
                              "mean_move_m": float(np.mean(moves))}
    if task == "workspace":
        summary["workspace"] = workspace_figures(core, grid, cfg.spawn_x, cfg.spawn_y)
    if setup is not None:
        summary["arm"] = setup.arm
        summary["arm_eval"] = arm_figures(outcomes, setup)
        summary["task_success"] = summary["arm_eval"]["task_success"]
    if record_quality:
        summary["rho"] = rho_summary(quality, [o.success for o in core])
        if quality_sink is not None:
            quality_sink.append((quality, np.array([o.success for o in core])))
    for o in outcomes:     # valid JSON: no NaN (an episode without a hold has no time to hold)
        if not np.isfinite(o["time_to_hold_s"]):
            o["time_to_hold_s"] = None
    summary["outcomes"] = outcomes
    return summary


def eval_title(summary: dict) -> str:
    arm = "" if summary.get("arm", "own") == "own" else f" + {summary['arm']} arm"
    name = summary.get("perturbation", {}).get("name", "nominal")
    perturbed = "" if name == "nominal" else f", perturbation {name}"
    return (f"{summary['policy']}{arm}, {summary.get('task', 'static')} protocol, on {summary['backend']} / "
            f"{summary['robot']}, objects {summary.get('objects', 'default')}{perturbed} (seed {summary['seed']})")


@dataclass(frozen=True)
class EvalRequest:
    """One evaluation as `bgr eval` asks for it: engine, robot, policy, objects, protocol, perturbation."""

    backend: str = "mujoco"
    robot: str | RobotSpec = "default"
    asset_dir: Path | None = None
    policy: str = "student"
    objects: str = "default"
    episodes: int = 50
    seed: int = 0
    num_envs: int = 0
    threads: int = 0
    arm: str | None = None
    task: str = "static"
    protocol: EvalProtocol = EvalProtocol()
    dynamic: DynamicProtocol = DynamicProtocol()
    grid: WorkspaceGrid = WorkspaceGrid()
    record_quality: bool = False
    perturbation: Perturbation = Perturbation()
    arm_controller: str = "dls"          # arm modules (bgr.arm_eval): "dls" | "qp"
    scene: str = "table"                 # "table" | "obstacles" | "bulb"
    smooth_arm: bool | None = None       # Ruckig smoothing; None: the deployment modules only


def evaluate_request(req: EvalRequest, progress: bool = True, quality_sink: list | None = None) -> dict:
    """evaluate() of one request: the summary dict (see docs/evaluation.md)."""
    return evaluate(req.backend, req.robot, req.policy, req.episodes, req.seed, req.num_envs, req.threads,
                    req.asset_dir, req.protocol, progress, objects=req.objects, arm=req.arm,
                    perturbation=req.perturbation, task=req.task, record_quality=req.record_quality,
                    dynamic=req.dynamic, grid=req.grid, quality_sink=quality_sink, arm_controller=req.arm_controller,
                    scene=req.scene, smooth_arm=req.smooth_arm)
