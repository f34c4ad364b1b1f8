"""The grasp-and-lift training task: timing, spawn area, domain randomisation and reward weights.

One episode: the arm starts at home, the training arm module reaches to a palm offset above the
object's estimated position, engages the hand, and lifts when the grasp score says so (Sec. III).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

from bgr.arm.fsm import TrainingArmConfig
from bgr.arm.timer import TimerArmConfig
from bgr.errors import UsageError
from bgr.geometry import quat_apply
from bgr.hand.module import STUDENT_OBS
from bgr.scene import SceneSpec
from bgr.tasks.assignments import parse_assignments



@dataclass(frozen=True)
class Randomization:
    """Per-episode domain randomisation ranges (the paper's Sec. IV-A list). Factors multiply nominal values."""

    object_mass_factor: tuple[float, float] = (0.5, 1.5)
    object_friction: tuple[float, float] = (0.7, 1.2)     # factor of each object's declared friction
    object_scales: tuple[float, ...] = (0.9, 1.0, 1.1)
    object_yaw: tuple[float, float] = (-np.pi, np.pi)
    palm_offset_xyz: tuple[float, float, float] = (0.015, 0.015, 0.01)   # +- m around the nominal offset, palm frame
    hand_v_max_factor: tuple[float, float] = (0.8, 1.2)
    hand_gain_factor: tuple[float, float] = (0.8, 1.2)
    disturbance_probability: float = 0.01      # per policy step, once lifted
    disturbance_speed: float = 0.2             # m/s, random direction

    @classmethod
    def none(cls) -> "Randomization":
        """No randomisation at all: nominal objects, gains and offsets (evaluation, tests)."""
        return cls((1.0, 1.0), (1.0, 1.0), (1.0,), (0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 1.0), (1.0, 1.0), 0.0, 0.0)


_RANGES = ("object_mass_factor", "object_friction", "object_yaw", "hand_v_max_factor", "hand_gain_factor")
_POSITIVE = ("object_mass_factor", "object_friction", "hand_v_max_factor", "hand_gain_factor")


def parse_randomization(items, base: Randomization | None = None) -> Randomization:
    """`base` (default: the training ranges) with `FIELD=VALUES` items applied (`bgr train --randomize`).

    Ranges take LO,HI (e.g. object_friction=0.4,1.2), object_scales one or more scales,
    palm_offset_xyz three half-widths in m, the disturbance fields one number.
    """
    base = Randomization() if base is None else base
    texts = parse_assignments(items, [f.name for f in fields(Randomization)], "--randomize", "object_friction=0.4,1.2")
    changes: dict = {}
    for key, text in texts.items():
        item = f"{key}={text}"
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            raise UsageError(f"--randomize {item!r}: expected comma-separated numbers, got {text!r}") from None
        if not all(np.isfinite(values)):
            raise UsageError(f"--randomize {item!r}: values must be finite")
        if key in _RANGES:
            if len(values) != 2 or values[0] > values[1]:
                raise UsageError(f"--randomize {item!r}: {key} expects LO,HI with LO <= HI")
            if key in _POSITIVE and values[0] <= 0:
                raise UsageError(f"--randomize {item!r}: {key} is a factor; expected LO > 0")
            changes[key] = values
        elif key == "object_scales":
            if not values or min(values) <= 0:
                raise UsageError(f"--randomize {item!r}: object_scales expects one or more scales > 0")
            changes[key] = values
        elif key == "palm_offset_xyz":
            if len(values) != 3 or min(values) < 0:
                raise UsageError(f"--randomize {item!r}: palm_offset_xyz expects three half-widths >= 0 (m)")
            changes[key] = values
        else:
            if len(values) != 1 or values[0] < 0 or (key == "disturbance_probability" and values[0] > 1):
                raise UsageError(f"--randomize {item!r}: {key} expects one number "
                                 f"{'in [0, 1]' if key == 'disturbance_probability' else '>= 0'}")
            changes[key] = values[0]
    return replace(base, **changes)


def parse_spawn(text: str) -> tuple[tuple[float, float], tuple[float, float]]:
    """`--spawn XMIN,XMAX,YMIN,YMAX` (world metres) -> (spawn_x, spawn_y) of GraspLiftConfig."""
    try:
        v = tuple(float(t) for t in str(text).split(","))
    except ValueError:
        v = ()
    if len(v) != 4 or not all(np.isfinite(v)) or v[0] >= v[1] or v[2] >= v[3]:
        raise UsageError(f"--spawn {text!r}: expected XMIN,XMAX,YMIN,YMAX in metres with XMIN < XMAX and YMIN < YMAX")
    return (v[0], v[1]), (v[2], v[3])


def with_workspace(cfg: "GraspLiftConfig", workspace) -> "GraspLiftConfig":
    """The task with a robot's own spawn box (its YAML's `workspace:`, a WorkspaceSpec; None: unchanged)."""
    if workspace is None:
        return cfg
    return replace(cfg, spawn_x=tuple(workspace.spawn_x), spawn_y=tuple(workspace.spawn_y))


@dataclass(frozen=True)
class GraspLiftConfig:
    """Everything that defines the task apart from the robot and the objects."""

    physics_steps_per_policy: int = 21          # 21 x 4 ms = 84 ms (11.9 Hz)
    episode_s: float = 10.0
    spawn_x: tuple[float, float] = (0.45, 0.60)   # object spawn box on the table, world metres
    spawn_y: tuple[float, float] = (-0.12, 0.12)
    # Palm target relative to the estimated top centre of the object, in the palm frame (x toward
    # the fingers, y away from the thumb, z the palm normal, pointing down): 6 cm back along the
    # fingers, so the object lies under the finger bases (HX5 flexion joints 6-9 cm ahead of the
    # palm centre) between the fingers and the down-swung thumb; 2.5 cm toward the little finger,
    # so the object sits on the thumb side, under the index and middle fingers that the thumb
    # opposes; palm face at the object's top. Tuned for the scripted closure (robots/default.yaml):
    # the palm 2 cm higher lost ~20 points of objects grasped.
    reach_offset: tuple[float, float, float] = (-0.06, 0.025, 0.0)
    # Palm orientation (wxyz) while reaching and lifting; None: the palm orientation at the robot's
    # home configuration (robot YAMLs put the palm facing down there).
    palm_quat: tuple[float, float, float, float] | None = None
    lift_height: float = 0.25                   # palm height above the table top in the lift phase (h_lift)
    # Rewards (times the control period).
    # Coverage is shaping: at 0.2 touching without lifting was a local optimum of the teacher (0 % success
    # after 0.4M frames; the deterministic policy kept 5-7 contacts and its score at 0.2, never lifting).
    coverage_weight: float = 0.05
    height_weight: float = 10.0
    hold_weight: float = 2.0
    height_cap: float = 0.15                    # z_max of the height term
    hold_tolerance: float = 0.05                # d_tol of the hold term
    fall_height: float = -0.05                  # object below table top by this much: terminated
    history: int = 5                            # H frames for the student observation
    beta: float = 0.5                           # synergy blending of Eq. 1
    randomization: Randomization = field(default_factory=Randomization)
    student_obs: str = "q_cmd"                  # student observation mode, one of STUDENT_OBS

    def __post_init__(self) -> None:
        if self.student_obs not in STUDENT_OBS:
            raise ValueError(f"GraspLiftConfig.student_obs: expected one of {STUDENT_OBS}, got {self.student_obs!r}")
        if int(self.physics_steps_per_policy) != self.physics_steps_per_policy or self.physics_steps_per_policy < 1:
            raise ValueError(f"GraspLiftConfig.physics_steps_per_policy: expected a positive integer, "
                             f"got {self.physics_steps_per_policy!r}")

    def lift_z(self, table_z: float) -> float:
        """Absolute palm height of the lift phase."""
        return table_z + self.lift_height

    def arm_config(self, table_z: float, palm_quat, **overrides):
        """Reach/lift geometry of this task as an arm-module config (TrainingArmConfig, or TimerArmConfig
        when `lift_delay` is given)."""

        cls = TimerArmConfig if "lift_delay" in overrides else TrainingArmConfig
        offset = quat_apply(np.asarray(palm_quat, dtype=float), np.asarray(self.reach_offset, dtype=float))
        return cls(reach_offset=tuple(offset), palm_quat=tuple(palm_quat), table_z=table_z,
                   h_lift=self.lift_z(table_z) - table_z, **overrides)

    def policy_dt(self, scene: SceneSpec) -> float:
        return self.physics_steps_per_policy * scene.physics.dt

    def max_policy_steps(self, scene: SceneSpec) -> int:
        return int(round(self.episode_s / self.policy_dt(scene)))


@dataclass
class EpisodeDraw:
    """Random quantities of n new episodes, drawn together so one seed fixes them all."""

    object_index: np.ndarray      # (n,)
    object_scale: np.ndarray      # (n,)
    mass_factor: np.ndarray       # (n,)
    friction: np.ndarray          # (n,)
    object_xy: np.ndarray         # (n, 2)
    object_yaw: np.ndarray        # (n,)
    palm_offset: np.ndarray       # (n, 3) added to the nominal reach offset
    v_max_factor: np.ndarray      # (n,)
    gain_factor: np.ndarray       # (n,)


class ObjectDeck:
    """Stratified training draws of (object, scale): every group's pairs dealt from a shuffled deck.

    Objects belong to groups (the sets of a mixture such as `ycb-proxy:3,default:1`); each draw picks
    a group with probability proportional to its weight, then deals the next card of that group's
    deck, which holds each of its (object, scale) pairs once and is reshuffled when it runs out. So
    every object of a group comes up at every scale once per pass through its deck, whatever its
    difficulty: hard objects are never starved the way i.i.d. draws can starve them for a while.
    """

    def __init__(self, groups: np.ndarray, weights, scales):
        self.groups = np.asarray(groups, dtype=np.int64)
        self.weights = np.asarray(weights, dtype=np.float64)
        self.scales = np.asarray(scales, dtype=np.float64)
        k = len(self.weights)
        if self.groups.ndim != 1 or not len(self.groups) or self.groups.min() < 0 or self.groups.max() >= k:
            raise ValueError(f"ObjectDeck: groups must be a non-empty vector of group ids in [0, {k})")
        missing = sorted(set(range(k)) - set(self.groups.tolist()))
        if missing:
            raise ValueError(f"ObjectDeck: groups {missing} have no object")
        if not np.all(np.isfinite(self.weights)) or np.any(self.weights <= 0):
            raise ValueError(f"ObjectDeck: group weights must be finite and > 0, got {self.weights.tolist()}")
        if not len(self.scales) or np.any(self.scales <= 0):
            raise ValueError(f"ObjectDeck: scales must be one or more values > 0, got {self.scales.tolist()}")
        # Card c of group g: object members[g][c // S] at scale index c % S.
        self.members = [np.flatnonzero(self.groups == g) for g in range(k)]
        self.restart()

    def restart(self) -> None:
        """Empty every deck: the next deal shuffles afresh (what reseeding an env does)."""
        self.decks = [np.zeros(0, dtype=np.int64) for _ in self.members]   # remaining cards, next first

    def deal(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(object index (n,), scale (n,)) of n new episodes."""
        S = len(self.scales)
        p = self.weights / self.weights.sum()
        group = rng.choice(len(p), size=n, p=p) if len(p) > 1 else np.zeros(n, dtype=np.int64)
        obj, scale = np.zeros(n, dtype=np.int64), np.zeros(n)
        for i, g in enumerate(group):
            if not len(self.decks[g]):
                self.decks[g] = rng.permutation(len(self.members[g]) * S)
            card, self.decks[g] = self.decks[g][0], self.decks[g][1:]
            obj[i], scale[i] = self.members[g][card // S], self.scales[card % S]
        return obj, scale

    def state_dict(self) -> dict:
        return {"decks": [d.copy() for d in self.decks]}

    def load_state_dict(self, state: dict) -> None:
        decks = [np.asarray(d, dtype=np.int64) for d in state["decks"]]
        sizes = [len(m) * len(self.scales) for m in self.members]
        if len(decks) != len(sizes) or any(len(d) > s or (len(d) and d.max() >= s) for d, s in zip(decks, sizes)):
            raise ValueError("ObjectDeck.load_state_dict: the decks are of another object mixture or scale list")
        self.decks = decks


def draw_episodes(rng: np.random.Generator, n: int, num_objects: int, cfg: GraspLiftConfig,
                  object_index: np.ndarray | None = None, deck: ObjectDeck | None = None) -> EpisodeDraw:
    """Draw n episodes; `object_index` fixes the objects (evaluation), else `deck` deals objects and
    scales (training), else objects are uniform."""
    r = cfg.randomization
    u = lambda lo_hi, size=None: rng.uniform(lo_hi[0], lo_hi[1], size=size if size is not None else n)  # noqa: E731
    if object_index is None and deck is not None:
        object_index, object_scale = deck.deal(rng, n)
    else:
        if object_index is None:
            object_index = rng.integers(0, num_objects, size=n)
        object_scale = rng.choice(np.asarray(r.object_scales, dtype=np.float64), size=n)
    return EpisodeDraw(
        object_index=np.asarray(object_index, dtype=np.int64),
        object_scale=object_scale,
        mass_factor=u(r.object_mass_factor),
        friction=u(r.object_friction),
        object_xy=np.stack([u(cfg.spawn_x), u(cfg.spawn_y)], axis=-1),
        object_yaw=u(r.object_yaw),
        palm_offset=rng.uniform(-1.0, 1.0, size=(n, 3)) * np.asarray(r.palm_offset_xyz),
        v_max_factor=u(r.hand_v_max_factor),
        gain_factor=u(r.hand_gain_factor),
    )
