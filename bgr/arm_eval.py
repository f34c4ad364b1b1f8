"""Evaluation of the arm modules: which module, controller and scene, the per-episode monitors and their figures.

Monitors watch every world of an evaluation env step by step (pure bookkeeping over backend readings):
- arm jerk: the peak third difference of the arm's joint command sequence at the physics step (what
  the servos are asked to follow; the smoothed sequence when Ruckig is on);
- obstacle contacts: policy steps in which some robot link touches an obstacle (backend contact flags);
- placement (pick-and-place): placed = the object ended within `place_radius` of the place position,
  at rest on the table, with the hand released (g = 0), once the arm module is done;
- bulb rotations (lightbulb): how far the bulb turned during each stroke; a stroke counts as a
  rotation when the bulb turned at least `min_fraction` of the stroke angle.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from bgr.arm.fsm import TrainingArm
from bgr.arm.deploy import LightbulbArm, LightbulbConfig, PickPlaceArm, PickPlaceConfig, TrackingArm
from bgr.arm.target import ScriptedTargetSource
from bgr.envs.deployment import Deployment
from bgr.tasks.grasp_lift.protocols import draw_move, episode_rng
from bgr.tasks.scenes import SceneChoice, draw_obstacle_poses, scene_choice

ARM_MODULES = ("fsm", "timer", "pick-place", "track", "lightbulb")
DEPLOYMENT_MODULES = ("pick-place", "track", "lightbulb")     # always Ruckig-smoothed
OBSTACLE_STREAM, PLACE_STREAM = 2, 3                          # episode_rng streams (0: draw, 1: dynamic move)


@dataclass(frozen=True)
class ArmEval:
    """The arm side of an evaluation: module, controller, scene, smoothing (None: on for deployment modules only).

    smoothed_approach_height: the Ruckig-smoothed training FSM reaches this far (m) above its reach
    target first and descends from there (ReachLiftConfig.approach_height); the unsmoothed one never does.
    """

    arm: str = "fsm"
    arm_controller: str = "dls"
    scene: str = "table"
    smooth_arm: bool | None = None
    pick_place: PickPlaceConfig = PickPlaceConfig()
    lightbulb: LightbulbConfig = LightbulbConfig()
    place_radius: float = 0.03
    min_place_move: float = 0.10
    min_fraction: float = 0.5
    smoothed_approach_height: float = 0.05

    def __post_init__(self) -> None:
        if self.arm not in ARM_MODULES:
            raise ValueError(f"arm: expected one of {ARM_MODULES}, got {self.arm!r}")
        Deployment(arm_controller=self.arm_controller)          # validates the controller name
        scene_choice(self.scene)                                # validates the scene name
        if self.arm == "lightbulb" and self.scene != "bulb":
            raise ValueError("arm 'lightbulb' needs scene 'bulb' (the bulb in its socket)")
        if self.smooth_arm is False and self.arm in DEPLOYMENT_MODULES:
            raise ValueError("deployment arm modules always run Ruckig-smoothed")
        if not self.smoothed_approach_height >= 0:
            raise ValueError(f"smoothed_approach_height: must be >= 0, got {self.smoothed_approach_height}")

    @property
    def smoothed(self) -> bool:
        return self.arm in DEPLOYMENT_MODULES if self.smooth_arm is None else bool(self.smooth_arm)

    @property
    def choice(self) -> SceneChoice:
        return scene_choice(self.scene)

    @property
    def deployment(self) -> Deployment:
        c = self.choice
        return Deployment(self.arm_controller, self.smoothed, c.obstacles, c.socket,
                          relax_on_release=self.arm == "pick-place")

    @property
    def is_default(self) -> bool:
        """The training arm on the training scene, unsmoothed: nothing of this evaluation differs from before."""
        return self.arm == "fsm" and self.arm_controller == "dls" and self.scene == "table" and not self.smoothed

    def arm_factory(self, sources: list):
        """A GraspLiftEnv arm factory for the deployment modules and the smoothed FSM (None: the method's own arm or the timer).

        `sources` receives the pick-and-place module's ScriptedTargetSource (the evaluation sets its places).
        """
        if self.arm == "pick-place":
            def make(n, geometry):
                sources.append(ScriptedTargetSource(n))
                return PickPlaceArm(n, geometry, sources[-1], self.pick_place)
            return make
        if self.arm == "fsm" and self.smoothed and self.smoothed_approach_height > 0:
            return lambda n, geometry: TrainingArm(n, replace(geometry, approach_height=self.smoothed_approach_height))
        if self.arm == "track":
            return TrackingArm
        if self.arm == "lightbulb":
            return lambda n, geometry: LightbulbArm(n, geometry, self.lightbulb)
        return None


# ----------------------------------------------------------------------------- monitors
def peak_jerk(samples: np.ndarray, dt: float) -> np.ndarray:
    """Peak |third finite difference| / dt^3 over time and joints of samples (N, K, n); 0 where K < 4."""
    if samples.shape[1] < 4:
        return np.zeros(samples.shape[0])
    return np.abs(np.diff(samples, n=3, axis=1)).max(axis=(1, 2)) / dt ** 3


class JerkMonitor:
    """Per-world peak commanded arm jerk (rad/s^3) since the episode started, continuous across policy steps."""

    def __init__(self, num_envs: int, dt: float):
        self.dt, self.tail, self.peak = dt, [None] * num_envs, np.zeros(num_envs)

    def reset(self, ids) -> None:
        for i in ids:
            self.tail[int(i)] = None
        self.peak[np.asarray(ids, dtype=int)] = 0.0

    def update(self, commands: np.ndarray, active: np.ndarray) -> None:
        for i in np.flatnonzero(active):
            seq = commands[i] if self.tail[i] is None else np.concatenate([self.tail[i], commands[i]])
            self.peak[i] = max(self.peak[i], float(peak_jerk(seq[None], self.dt)[0]))
            self.tail[i] = seq[-3:].copy()

    def record(self, i: int) -> dict:
        return {"peak_arm_jerk": float(self.peak[i])}


class ContactMonitor:
    """Per-world count of policy steps with a robot-obstacle contact (any robot link, any obstacle)."""

    def __init__(self, num_envs: int):
        self.steps = np.zeros(num_envs, dtype=np.int64)

    def reset(self, ids) -> None:
        self.steps[np.asarray(ids, dtype=int)] = 0

    def update(self, flags: np.ndarray, active: np.ndarray) -> None:
        self.steps += active & flags.any(axis=1)

    def record(self, i: int) -> dict:
        return {"arm_obstacle_contact_steps": int(self.steps[i]), "arm_obstacle_contact": bool(self.steps[i] > 0)}


class PlaceMonitor:
    """Pick-and-place outcome per world, decided `settle_s` after the arm module reports DONE; also where the
    object was when the hand first let go (release_error_m: set down on target, or moved by the release)."""

    def __init__(self, num_envs: int, radius: float, settle_s: float = 0.5):
        self.radius, self.settle_s = radius, settle_s
        self.place = np.zeros((num_envs, 3))
        self.done_at = np.full(num_envs, np.nan)
        self.error = np.full(num_envs, np.nan)
        self.released = np.zeros(num_envs, dtype=bool)
        self.was_engaged = np.zeros(num_envs, dtype=bool)
        self.release_error = np.full(num_envs, np.nan)   # object-to-place distance the step before the hand let go
        self.t = np.zeros(num_envs)

    def reset(self, ids, place: np.ndarray) -> None:
        ids = np.asarray(ids, dtype=int)
        self.place[ids], self.done_at[ids], self.error[ids], self.released[ids] = place, np.nan, np.nan, False
        self.was_engaged[ids], self.release_error[ids] = False, np.nan

    def update(self, t: np.ndarray, object_pos: np.ndarray, engage: np.ndarray, done: np.ndarray,
               active: np.ndarray) -> None:
        self.t = t
        self.done_at = np.where(active & done & np.isnan(self.done_at), t, self.done_at)
        held_at = self.error                  # where the object was at the last step (still held if engaged)
        self.error = np.where(active, np.linalg.norm(object_pos - self.place, axis=1), self.error)
        self.released = np.where(active, ~engage, self.released)
        let_go = active & self.was_engaged & ~engage & np.isnan(self.release_error)
        self.release_error = np.where(let_go, held_at, self.release_error)
        self.was_engaged = np.where(active, engage, self.was_engaged)

    @property
    def finished(self) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return self.t - self.done_at >= self.settle_s

    def record(self, i: int) -> dict:
        placed = bool(self.released[i] and self.error[i] < self.radius and not np.isnan(self.done_at[i]))
        return {"task_success": placed, "placed": placed, "place_error_m": float(self.error[i]),
                "release_error_m": float(self.release_error[i]),
                "released": bool(self.released[i]), "place": self.place[i].tolist()}


def bulb_yaw(quat: np.ndarray) -> np.ndarray:
    """Heading (rad) of each object's x axis about world z, from wxyz quaternions (N, 4)."""
    w, x, y, z = quat.T
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class BulbMonitor:
    """Bulb rotation per stroke: the unwrapped bulb heading accumulated while the arm is in ROTATE."""

    def __init__(self, num_envs: int, angle: float, min_fraction: float, required: int):
        self.angle, self.min_fraction, self.required = angle, min_fraction, required
        self.last_yaw = np.zeros(num_envs)
        self.turn = np.zeros(num_envs)              # bulb turn (rad) in the current stroke
        self.total = np.zeros(num_envs)
        self.strokes: list[list[float]] = [[] for _ in range(num_envs)]
        self.was_rotating = np.zeros(num_envs, dtype=bool)
        self.done = np.zeros(num_envs, dtype=bool)

    def reset(self, ids, yaw: np.ndarray) -> None:
        ids = np.asarray(ids, dtype=int)
        self.last_yaw[ids], self.turn[ids], self.total[ids] = yaw, 0.0, 0.0
        self.was_rotating[ids], self.done[ids] = False, False
        for i in ids:
            self.strokes[int(i)] = []

    def update(self, yaw: np.ndarray, rotating: np.ndarray, done: np.ndarray, active: np.ndarray) -> None:
        step = np.angle(np.exp(1j * (yaw - self.last_yaw)))         # wrapped increment: small per policy step
        self.last_yaw = np.where(active, yaw, self.last_yaw)
        self.total += np.where(active, step, 0.0)
        self.turn += np.where(active & (rotating | self.was_rotating), step, 0.0)
        ended = active & self.was_rotating & ~rotating
        for i in np.flatnonzero(ended):
            self.strokes[i].append(float(self.turn[i]))
        self.turn[ended] = 0.0
        self.was_rotating = np.where(active, rotating, self.was_rotating)
        self.done |= active & done

    @property
    def finished(self) -> np.ndarray:
        return self.done.copy()

    def record(self, i: int) -> dict:
        ok = [t >= self.min_fraction * self.angle for t in self.strokes[i]]
        run = best = 0
        for k in ok:
            run = run + 1 if k else 0
            best = max(best, run)
        return {"task_success": best >= self.required, "rotations_completed": int(sum(ok)),
                "consecutive_rotations": best, "stroke_turns_rad": self.strokes[i], "bulb_turn_rad": float(self.total[i])}


class ArmMonitors:
    """Everything an arm-module evaluation records per episode, driven by _run_chunk's streaming loop."""

    def __init__(self, env, setup: ArmEval, seed: int, sources: list):
        N = env.num_envs
        self.env, self.setup, self.seed = env, setup, seed
        self.source = sources[-1] if sources else None
        self.jerk = JerkMonitor(N, env.scene.physics.dt)
        self.contacts = ContactMonitor(N)
        self.place = PlaceMonitor(N, setup.place_radius) if setup.arm == "pick-place" else None
        c = setup.lightbulb
        self.bulb = BulbMonitor(N, c.angle, setup.min_fraction, c.repetitions) if setup.arm == "lightbulb" else None

    @property
    def decides(self) -> bool:
        """Whether the module's own goal (not the lift-and-hold protocol) ends an episode."""
        return self.place is not None or self.bulb is not None

    @property
    def finished(self) -> np.ndarray:
        return self.place.finished if self.place is not None else self.bulb.finished

    def started(self, ids: np.ndarray, draw_keys: list[int], cfg) -> None:
        """New episodes in worlds ids: obstacle poses and place positions from the episodes' own streams."""
        env = self.env
        self.jerk.reset(ids)
        self.contacts.reset(ids)
        est = env.episode.object_estimate
        layout = self.setup.choice.layout
        if layout is not None:
            poses = np.stack([draw_obstacle_poses(episode_rng(self.seed, k, OBSTACLE_STREAM), est[i, :2], layout,
                                                  env.table_z) for i, k in zip(ids, draw_keys)])
            env.set_obstacle_poses(ids, poses)
        if self.place is not None:
            xy = np.stack([draw_move(episode_rng(self.seed, k, PLACE_STREAM), est[i, :2], cfg.spawn_x, cfg.spawn_y,
                                     self.setup.min_place_move) for i, k in zip(ids, draw_keys)])
            self.source.set_place(ids, np.column_stack([xy, est[ids, 2]]))
            centre = np.column_stack([xy, env.episode.z_rest[ids]])        # where the object's centre should rest
            self.place.reset(ids, centre)
        if self.bulb is not None:
            pose, _ = env.backend.object_state()
            self.bulb.reset(ids, bulb_yaw(pose[ids, 3:]))

    def update(self, td, active: np.ndarray) -> None:
        env = self.env
        self.jerk.update(env.last_arm_commands, active)
        self.contacts.update(env.backend.obstacle_contact_flags(), active)
        if self.place is not None:      # the source's camera: the object's top centre, as the estimate at reset
            pos = td["object_position"].numpy().astype(np.float64)
            ids = np.flatnonzero(active)
            top = pos[ids] + (env.episode.object_estimate[ids, 2] - env.episode.z_rest[ids])[:, None] * [0, 0, 1]
            self.source.observe(ids, top)
            self.place.update(env.episode.steps * env.policy_dt, td["object_position"].numpy().astype(np.float64), td["engage"].reshape(-1).numpy(),
                              env.arm.done, active)
        if self.bulb is not None:
            pose, _ = env.backend.object_state()
            self.bulb.update(bulb_yaw(pose[:, 3:]), env.arm.lifting, env.arm.done, active)

    def record(self, i: int, protocol_success: bool) -> dict:
        out = {**self.jerk.record(i), **self.contacts.record(i)}
        task = self.place or self.bulb
        out.update(task.record(i) if task is not None else {"task_success": bool(protocol_success)})
        return out


def task_goal(setup: ArmEval) -> str:
    """What task_success means for this module, in words (the results tell it from the grasp protocol's figure)."""
    if setup.arm == "pick-place":
        return f"placed: object within {100 * setup.place_radius:.0f} cm of the place position, at rest, hand released"
    if setup.arm == "lightbulb":
        return f">= {setup.lightbulb.repetitions} consecutive rotations (bulb turned >= {setup.min_fraction:g} of each stroke)"
    return "the grasp protocol's success (lifted into the goal region and held)"


def arm_figures(outcomes: list[dict], setup: ArmEval) -> dict:
    """Summary figures of the arm side over fault-free episodes: task success, contacts, jerk, module extras."""
    valid = [o for o in outcomes if not o["physics_fault"]]
    n = max(len(valid), 1)
    jerk = [o["peak_arm_jerk"] for o in valid]
    out = {"arm_module": setup.arm, "arm_controller": setup.arm_controller, "scene": setup.scene,
           "arm_smoothing": setup.smoothed, "task_goal": task_goal(setup),
           "task_success": sum(o["task_success"] for o in valid) / n,
           "arm_obstacle_contact_rate": sum(o["arm_obstacle_contact"] for o in valid) / n,
           "arm_obstacle_contact_steps_mean": float(np.mean([o["arm_obstacle_contact_steps"] for o in valid])) if valid else 0.0,
           "peak_arm_jerk": {"max": float(np.max(jerk)) if jerk else 0.0,
                             "median": float(np.median(jerk)) if jerk else 0.0}}
    if setup.arm == "pick-place":
        err = [o["place_error_m"] for o in valid if np.isfinite(o["place_error_m"])]
        out["placed"] = out["task_success"]
        out["place_error_m_median"] = float(np.median(err)) if err else None
        rel = [o["release_error_m"] for o in valid if np.isfinite(o.get("release_error_m", np.nan))]
        out["release_error_m_median"] = float(np.median(rel)) if rel else None
        out["within_radius_at_release"] = sum(r < setup.place_radius for r in rel) / n
    if setup.arm == "lightbulb":
        out["rotations_completed_mean"] = float(np.mean([o["rotations_completed"] for o in valid])) if valid else 0.0
        out["consecutive_rotations_min_required"] = setup.lightbulb.repetitions
    return out
