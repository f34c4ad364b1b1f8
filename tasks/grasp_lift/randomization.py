"""Domain randomisation of the grasp-and-lift task: the ranges, their `--randomize` parser, and the draws of new episodes.

One generator fixes every random quantity of a batch of episodes (EpisodeDraw); training deals
objects and scales from a stratified deck (ObjectDeck), evaluation fixes them per episode.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING

import numpy as np

from bgr.errors import UsageError
from bgr.tasks.assignments import parse_assignments

if TYPE_CHECKING:
    from bgr.tasks.grasp_lift.config import GraspLiftConfig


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


def object_physics(objs, draw: EpisodeDraw, mass_factor: float = 1.0,
                   friction_factor: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(mass (n,), friction (n,)) of the objects of n new episodes: each object's declared value times its drawn
    factor times an evaluation perturbation's factor (factors of 1.0 leave every number bit-identical)."""
    mass, friction = draw.mass_factor * mass_factor, draw.friction * friction_factor
    return np.array([o.mass for o in objs]) * mass, np.array([o.friction for o in objs]) * friction


def servo_gains(kp0: np.ndarray, kd0: np.ndarray, hand: slice, gain_factor: np.ndarray,
                kp_factor: float = 1.0, kd_factor: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Servo gains (n, nq) of n new episodes: the hand's kp times its drawn factor, kd times the factor's square
    root (which keeps each servo's damping ratio), then an evaluation perturbation's kp and kd factors."""
    n = len(gain_factor)
    gains = np.asarray(gain_factor)[:, None]
    kp, kd = np.tile(kp0, (n, 1)), np.tile(kd0, (n, 1))
    kp[:, hand] *= gains
    kd[:, hand] *= np.sqrt(gains)
    kp[:, hand] *= kp_factor
    kd[:, hand] *= kd_factor
    return kp, kd


def draw_disturbances(rng: np.random.Generator, engaged: np.ndarray,
                      r: Randomization) -> tuple[np.ndarray, np.ndarray]:
    """(worlds, object velocity kicks (k, 6)) of one policy step: each engaged world is hit with probability
    `disturbance_probability`, at `disturbance_speed` in a uniformly random direction (no spin)."""
    if r.disturbance_probability <= 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 6))
    ids = np.flatnonzero(engaged & (rng.random(len(engaged)) < r.disturbance_probability))
    if not len(ids):
        return ids, np.zeros((0, 6))
    d = rng.normal(size=(len(ids), 3))
    d *= r.disturbance_speed / np.linalg.norm(d, axis=1, keepdims=True)
    return ids, np.concatenate([d, np.zeros_like(d)], axis=1)
