"""`deploy`: the student on a robot through the three-process runtime, behind the transfer-certificate gate.

A real driver starts only with a passing, untampered transfer certificate for exactly this
checkpoint file and robot YAML (`bgr.transfer.require_certificate`); the sim driver needs none.
With the sim driver the episodes are the evaluation's (`bgr.evaluate`: same plan, same per-episode
draws, same success rule), so `results.json` compares with `bgr eval` figure for figure.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np

import bgr
from bgr.real.runtime.config import EpisodeSpec, RealRobotConfig, RuntimeConfig, table_z
from bgr.real.runtime.faults import FaultPlan
from bgr.real.runtime.supervisor import run
from bgr.tasks.grasp_lift.evaluation import EpisodeOutcome, EvalProtocol, summarize
from bgr.transfer import CertificateError, require_certificate
from bgr.io import atomic_write_text
from bgr.learn.checkpoint import CheckpointError, load_checkpoint
from bgr.transfer.provenance import checkpoint_path
from bgr.tasks.grasp_lift import draw_episodes
from bgr.tasks.grasp_lift.placement import place_objects
from bgr.tasks.grasp_lift.protocols import episode_rng, static_plan
from bgr.evaluate import evaluation_config, resolve_objects
from bgr.objects.library import materialize
from bgr.real.runtime.arm_loop import palm_quat_of
from bgr.robot.loader import load_robot
from bgr.learn.checkpoint import file_sha256

DRIVERS = ("sim", "real")


class DeployError(RuntimeError):
    """The deployment is refused before anything moves (the message says which rule or input)."""


@dataclass(frozen=True)
class DeployConfig:
    """What `bgr deploy` runs: driver, robot YAML, checkpoint, objects, episodes, seed, outputs, faults."""

    driver: str = "sim"
    robot: str = "default"
    checkpoint: str = "student"
    objects: str = "default"
    episodes: int = 20
    seed: int = 0
    out: str | None = None
    backend: str = "mujoco"
    transport: str = "shm"
    certificate: str | None = None
    real: RealRobotConfig | None = None
    fault: FaultPlan = FaultPlan()
    sim_start_q: tuple[float, ...] | None = None
    max_run_s: float = 3600.0
    clock: str = "robot"          # RuntimeConfig.clock: "robot" (joint-state stamps: sim time here) or "wall"


def gate(config: DeployConfig):
    """The transfer certificate of a real deployment (DeployError naming the failed rule); None for sim."""
    if config.driver not in DRIVERS:
        raise DeployError(f"driver: expected one of {DRIVERS}, got {config.driver!r}")
    if config.driver == "sim":
        return None

    if config.real is None:
        raise DeployError("driver 'real' needs the robot's connection (RealRobotConfig: Flexiv serial, hand port)")
    try:
        return require_certificate(config.checkpoint, config.robot, config.certificate)
    except CertificateError as err:
        raise DeployError(f"refusing to start the real robot: {err}") from None


def _student(config: DeployConfig, spec):
    """(checkpoint path, payload) of the student to deploy; only students run blind."""

    path = checkpoint_path(config.checkpoint, spec)
    if not path.is_file():
        raise DeployError(f"checkpoint {config.checkpoint!r}: no such file ({path})")
    try:
        return path, load_checkpoint(path, kind="student", robot=spec)
    except CheckpointError as err:
        raise DeployError(f"checkpoint {path}: {err}") from None


def plan_episodes(task, objects, episodes: int, seed: int, table_z: float, palm_quat) -> tuple[EpisodeSpec, ...]:
    """The evaluation's static plan with the evaluation's per-episode draws (bgr.evaluate._run_chunk)."""

    plan = static_plan(episodes, len(objects), task.spawn_x, task.spawn_y)
    used = sorted(set(plan.object_index.tolist()))
    local = {k: j for j, k in enumerate(used)}
    out = []
    for r in range(len(plan)):
        k = int(plan.object_index[r])
        c = replace(task, spawn_x=tuple(plan.spawn_x[r]), spawn_y=tuple(plan.spawn_y[r]))
        d = draw_episodes(episode_rng(seed, plan.draw_key[r]), 1, len(used), c, np.array([local[k]]))
        obj = objects[k].scaled(float(d.object_scale[0]))
        p = place_objects([obj], d.object_xy, d.object_yaw, d.palm_offset, table_z, palm_quat, task)
        out.append(EpisodeSpec(r, k, objects[k].name, float(d.object_scale[0]), float(obj.mass * d.mass_factor[0]),
                               float(obj.friction * d.friction[0]), tuple(p.pose[0]), float(p.z_rest[0]),
                               tuple(p.estimate[0]), tuple(p.reach_offset[0]), tuple(p.goal[0])))
    return tuple(out)


def runtime_config(config: DeployConfig, out: Path) -> RuntimeConfig:
    """The processes' configuration: the student's task config (beta, observation mode) and the episodes."""

    spec = load_robot(config.robot)
    path, payload = _student(config, spec)
    protocol = EvalProtocol()
    task = replace(evaluation_config(protocol), beta=float(payload.get("beta", 0.5)),
                   student_obs=str(payload.get("student_obs", "q_cmd")))
    label, specs = resolve_objects(config.objects)
    episodes = plan_episodes(task, materialize(specs), config.episodes, config.seed, table_z(), palm_quat_of(spec, task))
    return RuntimeConfig(robot=str(Path(spec.source).resolve()), checkpoint=str(path), out=str(out),
                         driver=config.driver, backend=config.backend, objects=label, task=task, protocol=protocol,
                         episodes=episodes, transport=config.transport, prefix=f"bgr{os.getpid()}",
                         fault=config.fault, sim_start_q=config.sim_start_q, real=config.real,
                         max_run_s=config.max_run_s, clock=config.clock)


def deploy(config: DeployConfig) -> dict:
    """Gate, run the three processes, write DIR/results.json (the evaluation's keys) and the run record."""
    if config.episodes < 1:
        raise DeployError(f"episodes: expected a positive integer, got {config.episodes}")
    cert = gate(config)
    out = Path(config.out or f"runs/deploy-{time.strftime('%Y%m%d-%H%M%S')}")
    out.mkdir(parents=True, exist_ok=True)
    rc = runtime_config(config, out)

    spec = load_robot(rc.robot)
    t0 = time.perf_counter()
    report = run(rc, spec.arm.dof, spec.hand.group.dof)
    return write_results(config, rc, out, asdict(report), cert, time.perf_counter() - t0)


def write_results(config: DeployConfig, rc: RuntimeConfig, out: Path, supervisor: dict, cert, wall_s: float) -> dict:
    """DIR/results.json from the run's outcomes and timing: the evaluation's keys, then the runtime's."""

    outcomes = json.loads((out / "outcomes.json").read_text())
    core = [EpisodeOutcome(**{f.name: (np.nan if o[f.name] is None else o[f.name]) for f in fields(EpisodeOutcome)})
            for o in outcomes]
    summary = summarize(core) if core else {"episodes": 0}
    summary.update(backend=config.backend if config.driver == "sim" else "real", policy="student",
                   robot=load_robot(rc.robot).name, objects=rc.objects, seed=config.seed, checkpoint=str(rc.checkpoint),
                   checkpoint_sha256=file_sha256(rc.checkpoint), bgr_version=bgr.__version__, driver=config.driver,
                   transport=config.transport, clock=config.clock, fault=asdict(config.fault), wall_time_s=wall_s,
                   certificate=None if cert is None else str(cert.path), supervisor=supervisor,
                   load_average=os.getloadavg(), timing=_timing(out), outcomes=outcomes)
    atomic_write_text(out / "results.json", json.dumps(summary, indent=1, default=_json_default))
    return summary


def _timing(out: Path) -> dict:
    """Each loop's period figures and the reading-to-command latencies (s)."""
    t = {p.stem: json.loads(p.read_text()) for p in sorted((out / "timing").glob("*.json"))}
    rec = np.load(out / "record.npz")
    for topic in ("arm", "hand", "arm_wall", "hand_wall"):
        lat = rec[f"{topic}_latency"]
        if lat.size:
            t[f"{topic}_latency"] = {"p50_s": float(np.percentile(lat, 50)), "p99_s": float(np.percentile(lat, 99)),
                                     "max_s": float(lat.max()), "count": int(lat.size)}
    return t


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return str(x)
