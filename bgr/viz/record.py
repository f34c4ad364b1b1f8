"""One evaluation episode on any engine, recorded as states per policy step (joints, object, palm, signals).

The episode is the one `bgr eval --objects SET --seed S` runs for the object: the static plan's
row of that object, drawn from its own `episode_rng`, so every engine starts from the same draw.
A record holds states, not physics: MuJoCo's renderer can replay it (bgr.viz.replay).
"""

from __future__ import annotations

import io
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from bgr.geometry import quat_apply
from bgr.io import atomic_write_bytes
from bgr.evaluate import resolve_objects
from bgr.robot.loader import load_robot
from bgr.envs.grasp_lift import GraspLiftEnv
from bgr.evaluate import evaluation_config, make_method, planned_draw
from bgr.tasks.grasp_lift.evaluation import EpisodeTracker, EvalProtocol
from bgr.tasks.grasp_lift.protocols import static_plan


@dataclass(frozen=True)
class EpisodeConfig:
    """Which episode to run: engine, policy (student|teacher|scripted|FILE), object set and object name, robot, seed."""

    backend: str = "mujoco"
    policy: str = "student"
    objects: str = "default"
    object: str | None = None          # name in the set; None: its first object
    robot: str = "default"
    seed: int = 0
    seconds: float = 6.0               # recorded length (the evaluation window is 30 s)
    asset_dir: str | None = None

    def __post_init__(self):
        if not self.seconds > 0:
            raise ValueError(f"seconds: expected a positive duration, got {self.seconds}")


FRAME_FIELDS = ("t", "q", "object_pose", "palm_link_pose", "engage", "score", "contacts", "held")


@dataclass
class EpisodeRecord:
    """States at t = 0 (after reset) and after every policy step: T frames."""

    config: EpisodeConfig
    episode: int                 # the plan row (= draw key) of the object in `bgr eval`
    object_scale: float
    palm_offset: np.ndarray      # (3,) palm frame origin in the palm link frame
    t: np.ndarray                # (T,) s
    q: np.ndarray                # (T, nq) joint positions, RobotSpec.joint_names order
    object_pose: np.ndarray      # (T, 7) world pose of the object
    palm_link_pose: np.ndarray   # (T, 7) world pose of the palm link, as the engine reports it
    engage: np.ndarray           # (T,) bool
    score: np.ndarray            # (T,) grasp score
    contacts: np.ndarray         # (T,) hand contact links touching the object
    held: np.ndarray             # (T,) bool: the evaluation's success rule has been met

    def __len__(self) -> int:
        return len(self.t)

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.0

    def palm_position(self) -> np.ndarray:
        """(T, 3) world position of the palm frame."""
        return self.palm_link_pose[:, :3] + quat_apply(self.palm_link_pose[:, 3:], self.palm_offset)

    def save(self, path: str | Path) -> Path:
        """Atomic .npz with the arrays and the config as JSON."""
        arrays = {k: getattr(self, k) for k in FRAME_FIELDS + ("palm_offset",)}
        meta = dict(config=asdict(self.config), episode=self.episode, object_scale=self.object_scale)
        buf = io.BytesIO()
        np.savez_compressed(buf, meta=np.array(json.dumps(meta)), **arrays)
        return atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> EpisodeRecord:
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in z.files if k != "meta"}
        return cls(config=EpisodeConfig(**meta["config"]), episode=int(meta["episode"]),
                   object_scale=float(meta["object_scale"]), **arrays)


def episode_objects(cfg: EpisodeConfig):
    """(robot spec, object set, index of the chosen object in it), with a ValueError naming the set's objects."""

    spec = load_robot(cfg.robot, asset_dir=cfg.asset_dir)
    _, specs = resolve_objects(cfg.objects)
    names = [o.name for o in specs]
    name = names[0] if cfg.object is None else cfg.object
    if name not in names:
        shown = ", ".join(names[:12]) + (f", ... ({len(names)} objects)" if len(names) > 12 else "")
        raise ValueError(f"object {name!r} is not in object set {cfg.objects!r}: {shown}")
    return spec, specs, names.index(name)


def record_episode(cfg: EpisodeConfig, progress: bool = False) -> EpisodeRecord:
    """Run the episode of `cfg` with one world and return its states (progress on stderr every 10 s)."""

    spec, specs, k = episode_objects(cfg)
    protocol = EvalProtocol()
    method = make_method(cfg.policy, spec, evaluation_config(protocol), None)
    plan = static_plan(len(specs), len(specs), method.config.spawn_x, method.config.spawn_y)
    env = GraspLiftEnv(cfg.backend, spec, (specs[k],), num_envs=1, config=method.config, seed=cfg.seed,
                       num_threads=1, asset_dir=cfg.asset_dir, **method.env_kwargs)
    try:
        env.set_seed(cfg.seed)        # as `bgr eval` seeds an env whose chunk starts at episode 0
        policy = method.make_policy(env)
        env.plan_episodes(np.array([0]), [planned_draw(plan, k, method.config, cfg.seed, 1, 0)])
        td = env.reset()
        tracker = EpisodeTracker(1, protocol, env.policy_dt)
        tracker.reset(np.array([0]))
        steps = max(int(round(cfg.seconds / env.policy_dt)), 1)
        rows, last = [], time.perf_counter()
        palm_link = spec.hand.palm.link
        for n in range(steps + 1):
            be = env.backend
            rows.append((n * env.policy_dt, be.joint_state()[0][0], be.object_state()[0][0], be.link_pose(palm_link)[0],
                         bool(td["engage"].reshape(-1)[0]), float(td["grasp_score"].reshape(-1)[0]),
                         int(be.contact_flags()[0].sum()), bool(tracker.succeeded[0])))
            if n == steps:
                break
            td = env.step(policy(td))["next"]
            fault = td["physics_fault"].reshape(-1).numpy()
            tracker.update(env.episode.steps * env.policy_dt, td["object_position"].numpy().astype(np.float64),
                           td["goal_position"].numpy().astype(np.float64), env.episode.z_rest,
                           td["lifting"].reshape(-1).numpy(), fault, td["terminated"].reshape(-1).numpy() & ~fault)
            if progress and time.perf_counter() - last > 10.0:
                last = time.perf_counter()
                print(f"[record {cfg.backend}] {n + 1}/{steps} steps", file=sys.stderr, flush=True)
        scale = float(env.object_scale[0])
    finally:
        env.close()
    cols = list(zip(*rows))
    return EpisodeRecord(cfg, episode=k, object_scale=scale, palm_offset=np.asarray(spec.hand.palm.pos, float),
                         t=np.array(cols[0]), q=np.array(cols[1]), object_pose=np.array(cols[2]),
                         palm_link_pose=np.array(cols[3]), engage=np.array(cols[4]), score=np.array(cols[5]),
                         contacts=np.array(cols[6]), held=np.array(cols[7]))
