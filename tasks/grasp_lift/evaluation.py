"""The paper's static evaluation protocol (Sec. IV-A) and its summary figures.

Each episode gets a 30 s window with re-grasping allowed; it succeeds when the object stays within
10 cm of the target above the table for 2 s without a break. Episodes with a physics fault are
counted apart and never enter the success figures.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np


@dataclass(frozen=True)
class EvalProtocol:
    """Window, success radius around the target and required hold time (SI units)."""

    window_s: float = 30.0
    success_radius: float = 0.10
    hold_s: float = 2.0
    min_lift: float = 0.03         # the object must also be this far above its rest height


@dataclass
class EpisodeOutcome:
    """What happened in one evaluation episode."""

    object_name: str
    success: bool
    time_to_hold_s: float          # start of the successful 2 s hold; nan if none
    attempts: int                  # lifts started (reach -> lift transitions)
    successful_attempts: int       # attempts during which the success was reached (0 or 1)
    physics_fault: bool
    episode: int = -1              # index in the evaluation's episode plan (-1: not from a plan)
    cell: int = -1                 # workspace-grid cell of the spawn position (-1: not a workspace run)
    fault_reason: str = ""         # why the episode faulted, in the engine's words ('' without a fault)
    engaged: bool | None = None    # the arm engaged the hand at some step (None: the caller did not say)
    touched: bool | None = None    # an inner hand link touched the object at some step (None: not observed)
    max_lift_m: float = float("nan")   # the object's highest point above its rest height during the episode
    fell: bool = False             # the episode ended early without a fault: the object fell off the table

    @property
    def regrasps(self) -> int:
        """Re-grasps of the episode: lifts started after the first one (attempts - 1, never negative)."""
        return max(self.attempts - 1, 0)


@dataclass
class EpisodeTracker:
    """Applies the success rule step by step to N worlds (pure bookkeeping, no physics)."""

    num_envs: int
    protocol: EvalProtocol
    dt: float
    hold_start: np.ndarray = field(init=False)
    success_time: np.ndarray = field(init=False)
    attempts: np.ndarray = field(init=False)
    success_attempt: np.ndarray = field(init=False)
    fault: np.ndarray = field(init=False)
    ended: np.ndarray = field(init=False)
    was_lifting: np.ndarray = field(init=False)
    engaged: np.ndarray = field(init=False)
    touched: np.ndarray = field(init=False)
    max_lift: np.ndarray = field(init=False)
    observed: set = field(init=False)       # which of "engage", "touching" the caller reports

    def __post_init__(self) -> None:
        N = self.num_envs
        self.hold_start = np.full(N, np.nan)
        self.success_time = np.full(N, np.nan)
        self.attempts = np.zeros(N, dtype=np.int64)
        self.success_attempt = np.zeros(N, dtype=np.int64)
        self.fault = np.zeros(N, dtype=bool)
        self.ended = np.zeros(N, dtype=bool)
        self.was_lifting = np.zeros(N, dtype=bool)
        self.engaged = np.zeros(N, dtype=bool)
        self.touched = np.zeros(N, dtype=bool)
        self.max_lift = np.full(N, -np.inf)
        self.observed = set()

    @property
    def succeeded(self) -> np.ndarray:
        return ~np.isnan(self.success_time)

    @property
    def finished(self) -> np.ndarray:
        """Worlds whose outcome is decided: succeeded, faulted, or ended (the object fell off the table)."""
        return self.succeeded | self.fault | self.ended

    def reset(self, ids) -> None:
        """Start new episodes in worlds `ids` (streaming evaluation: a finished world gets the next episode)."""
        ids = np.asarray(ids, dtype=np.int64)
        self.hold_start[ids] = np.nan
        self.success_time[ids] = np.nan
        self.attempts[ids] = 0
        self.success_attempt[ids] = 0
        self.fault[ids] = False
        self.ended[ids] = False
        self.was_lifting[ids] = False
        self.engaged[ids] = False
        self.touched[ids] = False
        self.max_lift[ids] = -np.inf

    def update(self, t, object_pos: np.ndarray, goal: np.ndarray, z_rest: np.ndarray,
               lifting: np.ndarray, fault: np.ndarray, ended: np.ndarray | None = None,
               engage: np.ndarray | None = None, touching: np.ndarray | None = None) -> None:
        """Record the state at time t (s since the episode started; a scalar or one per world) for every world.

        `ended` marks episodes that terminated without a fault (the object fell): they fail, and
        nothing that happens in that world afterwards counts. `engage` (the arm's signal) and
        `touching` (an inner hand link on the object), where given, let `failure_mode` say where a
        failed episode stopped.
        """
        t = np.broadcast_to(np.asarray(t, dtype=np.float64), (self.num_envs,))
        live = ~self.finished
        self.fault |= fault & live
        live &= ~fault
        if ended is not None:
            self.ended |= ended & live
            live &= ~ended
        if engage is not None:
            self.observed.add("engage")
            self.engaged |= engage & live
        if touching is not None:
            self.observed.add("touching")
            self.touched |= touching & live
        lift = object_pos[:, 2] - z_rest
        self.max_lift[live] = np.maximum(self.max_lift[live], lift[live])
        self.attempts += (lifting & ~self.was_lifting & live)
        self.was_lifting = lifting.copy()
        inside = ((np.linalg.norm(object_pos - goal, axis=1) < self.protocol.success_radius)
                  & (lift > self.protocol.min_lift))
        start = live & inside & np.isnan(self.hold_start)
        self.hold_start[start] = t[start] - self.dt      # the object entered the region during this step
        self.hold_start[live & ~inside] = np.nan
        with np.errstate(invalid="ignore"):
            done = live & inside & (t - self.hold_start >= self.protocol.hold_s - 1e-9)
        self.success_time[done] = self.hold_start[done]
        self.success_attempt[done & (self.attempts > 0)] = 1

    def outcome(self, i: int, object_name: str, episode: int = -1, cell: int = -1) -> EpisodeOutcome:
        """The outcome so far of world i's episode."""
        return EpisodeOutcome(object_name, bool(self.succeeded[i]), float(self.success_time[i]),
                              int(self.attempts[i]), int(self.success_attempt[i]), bool(self.fault[i]),
                              episode, cell,
                              engaged=bool(self.engaged[i]) if "engage" in self.observed else None,
                              touched=bool(self.touched[i]) if "touching" in self.observed else None,
                              max_lift_m=float(self.max_lift[i]) if np.isfinite(self.max_lift[i]) else float("nan"),
                              fell=bool(self.ended[i]))

    def outcomes(self, object_names: list[str]) -> list[EpisodeOutcome]:
        return [self.outcome(i, object_names[i]) for i in range(self.num_envs)]


FAILURE_MODES = {
    "never_engaged": "the arm never engaged the hand (the palm stopped short of its target, not still)",
    "no_contact": "engaged, but no inner hand link touched the object",
    "no_lift": "touched, but the score never called a lift",
    "slipped_at_lift": "lifted, but the object stayed on the table (slips at lift-off)",
    "dropped": "the object left the table but was never held 2 s in the goal region",
    "fell": "the object fell off the table",
    "unknown": "the run did not record where the episode stopped",
}


def failure_mode(o: EpisodeOutcome, min_lift: float = EvalProtocol.min_lift) -> str:
    """Where a failed episode stopped, as a key of FAILURE_MODES: '' for a success or a physics fault.

    The stages are checked from the last the episode reached back to the first: fall, lift-off,
    hold, lift call, contact, engage.
    """
    if o.success or o.physics_fault:
        return ""
    if o.fell:
        return "fell"
    if o.attempts > 0:
        if not np.isfinite(o.max_lift_m):
            return "unknown"
        return "slipped_at_lift" if o.max_lift_m <= min_lift else "dropped"
    if o.engaged is not True and o.engaged is not False:     # None, or nan from a JSON round trip
        return "unknown"
    if not o.engaged:
        return "never_engaged"
    if o.touched is False:
        return "no_contact"
    return "no_lift" if o.touched else "unknown"


def summarize(outcomes: list[EpisodeOutcome]) -> dict:
    """The paper's figures over episodes without a physics fault; rates are fractions in [0, 1].

    Re-grasps (attempts - 1 per episode): their mean, the episodes with at least one, and the
    successes that came after at least one re-grasp (the re-grasp ability of Table II). Failed
    episodes are counted by `failure_mode`, in total and per object.
    """
    valid = [o for o in outcomes if not o.physics_fault]
    attempts = sum(o.attempts for o in valid)
    regrasps = [o.regrasps for o in valid]
    hold_times = [o.time_to_hold_s for o in valid if o.success]
    per_object: dict[str, dict] = {}
    for o in valid:
        entry = per_object.setdefault(o.object_name, {"episodes": 0, "grasped": 0})
        entry["episodes"] += 1
        entry["grasped"] += int(o.success)
        mode = failure_mode(o)
        if mode:
            entry.setdefault("failures", {})
            entry["failures"][mode] = entry["failures"].get(mode, 0) + 1
    modes: dict[str, int] = {}
    for e in per_object.values():
        for k, v in e.get("failures", {}).items():
            modes[k] = modes.get(k, 0) + v
    reasons: dict[str, int] = {}
    for o in outcomes:
        if o.physics_fault:
            key = o.fault_reason or "unknown"
            reasons[key] = reasons.get(key, 0) + 1
    return {
        "episodes": len(outcomes),
        "valid_episodes": len(valid),
        "objects_grasped": (sum(o.success for o in valid) / len(valid)) if valid else 0.0,
        "per_attempt_success": (sum(o.successful_attempts for o in valid) / attempts) if attempts else 0.0,
        "attempts": attempts,
        "time_to_hold_s": float(np.mean(hold_times)) if hold_times else None,
        "physics_faults": len(outcomes) - len(valid),
        "fault_reasons": dict(sorted(reasons.items(), key=lambda kv: (-kv[1], kv[0]))),
        "regrasps_mean": float(np.mean(regrasps)) if regrasps else 0.0,
        "episodes_with_regrasp": sum(r > 0 for r in regrasps),
        "successes_after_regrasp": sum(o.success and o.regrasps > 0 for o in valid),
        "failure_modes": dict(sorted(modes.items(), key=lambda kv: (-kv[1], kv[0]))),
        "per_object": per_object,
    }


def grasped_label(summary: dict) -> str:
    """'objects grasped', marked as the grasp protocol's figure where an arm module has a goal of its own."""
    a = summary.get("arm_eval") or {}
    own = a.get("arm_module") in ("pick-place", "lightbulb")
    return "objects grasped (grasp protocol, not the module's goal)" if own else "objects grasped"


def format_table(summary: dict, title: str) -> str:
    """A small fixed-width table of the headline figures."""
    tth = summary["time_to_hold_s"]
    rows = [
        ("episodes", f"{summary['episodes']}"),
        (grasped_label(summary), f"{100 * summary['objects_grasped']:.1f} %"),
        ("per-attempt success", f"{100 * summary['per_attempt_success']:.1f} %  ({summary['attempts']} attempts)"),
        ("mean time to hold", "n/a" if tth is None else f"{tth:.2f} s"),
        ("re-grasps per episode", f"{summary.get('regrasps_mean', 0.0):.2f}  "
                                  f"({summary.get('successes_after_regrasp', 0)} successes after a re-grasp)"),
        ("episodes with a physics fault", f"{summary['physics_faults']}" + fault_breakdown(summary)),
        *arm_rows(summary),
    ]
    width = max(len(k) for k, _ in rows)
    lines = [title, "-" * max(len(title), width + 24)]
    lines += [f"{k:<{width}}  {v}" for k, v in rows]
    return "\n".join(lines)


def arm_rows(summary: dict) -> list[tuple[str, str]]:
    """(label, value) rows of an arm-module evaluation's figures (summary["arm_eval"]); none without one."""
    a = summary.get("arm_eval")
    if not a:
        return []
    rows = [("arm module", f"{a['arm_module']}, {a['arm_controller']} controller, scene {a['scene']}, "
                           f"{'Ruckig-smoothed' if a['arm_smoothing'] else 'unsmoothed'}"),
            ("task success", f"{100 * a['task_success']:.1f} %" + (f"  ({a['task_goal']})" if a.get("task_goal") else ""))]
    if "placed" in a:
        err = a.get("place_error_m_median")
        rows.append(("placed", f"{100 * a['placed']:.1f} %" + ("" if err is None else
                                                                 f"  (median error {100 * err:.1f} cm)")))
        if a.get("release_error_m_median") is not None:
            rows.append(("within 3 cm when the hand let go", f"{100 * a['within_radius_at_release']:.1f} %  "
                         f"(median {100 * a['release_error_m_median']:.1f} cm)"))
    jerk = a.get("peak_arm_jerk") or {}
    if jerk.get("median") is not None:
        rows.append(("peak arm jerk", f"median {jerk['median']:.1f}, max {jerk['max']:.1f} rad/s^3"))
    rows.append(("episodes touching an obstacle", f"{100 * a['arm_obstacle_contact_rate']:.1f} %"))
    return rows


def fault_breakdown(summary: dict) -> str:
    """' (reason: count, ...)' of a summary's faulted episodes, '' without any (or from before reasons)."""
    reasons = summary.get("fault_reasons") or {}
    return f"  ({', '.join(f'{r}: {k}' for r, k in reasons.items())})" if reasons else ""


def protocol_dict(protocol: EvalProtocol) -> dict:
    return asdict(protocol)
