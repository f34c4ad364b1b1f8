"""Write robots/default/postures.yaml: grasp-taxonomy postures of the default robot's HX5-like hand.

Run from the repository root: `python robots/default/make_postures.py`. Each grasp type of Feix et al.'s
GRASP taxonomy (33 types) is authored below in joint space for this hand, at three apertures
(object sizes). Power and intermediate types are authored joint by joint. For the thumb-opposed
precision types only the fingers' nominal flexion is authored; the thumb and the flexion of the
opposing fingers are then solved (bounded least squares, forward kinematics of the robot's URDF) so
that the thumb pad sits opposite the fingers' pads across an object of the stated width, pads
anti-parallel, staying close to the authored flexion. Every posture is checked against the URDF limits.
Checked separately (MuJoCo, composed URDF): no two non-adjacent hand links interpenetrate by more than
3 mm in any posture.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from bgr.robot.loader import load_robot
from bgr.robot.urdf import robot_model

OUT = Path(__file__).with_name("postures.yaml")
PALM_LINK = "hx5_d20_right_base"
FINGERS = ("thumb", "index", "middle", "ring", "little")
# Pad of each distal link: (link, pad centre in the link frame, pad normal in the link frame, pad radius).
PADS = {"thumb": ("finger_r_link4", (0.0, 0.035, 0.0), (0.0, 0.0, 1.0), 0.010),
        "index": ("finger_r_link8", (0.0, 0.0, 0.022), (1.0, 0.0, 0.0), 0.0095),
        "middle": ("finger_r_link12", (0.0, 0.0, 0.022), (1.0, 0.0, 0.0), 0.0095),
        "ring": ("finger_r_link16", (0.0, 0.0, 0.022), (1.0, 0.0, 0.0), 0.0095),
        "little": ("finger_r_link20", (0.0, 0.0, 0.022), (1.0, 0.0, 0.0), 0.0095)}
APERTURES = (0.0, 0.5, 1.0)      # small, medium, large object of each type
SPREAD = np.array([-1.0, -1.0 / 3.0, 1.0 / 3.0, 1.0])   # abduction pattern index..little (+ spreads)


@dataclass(frozen=True)
class GraspType:
    """One taxonomy entry: its authored posture at aperture a in [0, 1] and, for precision types, the opposition."""

    name: str
    feix: int                     # number in Feix et al. (2016); 0 = not in the taxonomy
    category: str                 # power | intermediate | precision | open
    thumb: tuple                  # (j1, j2, j3, j4) at a = 0 and a = 1: ((...), (...))
    fingers: tuple                # per finger index..little: ((abd, mcp, pip, dip) at a=0, (...) at a=1)
    oppose: tuple[str, ...] = ()  # fingers the thumb opposes (precision), solved by IK
    width: tuple[float, float] = (0.0, 0.0)   # object width at a = 0 and a = 1, m
    note: str = ""


def lerp(pair, a: float) -> np.ndarray:
    lo, hi = (np.asarray(p, dtype=float) for p in pair)
    return (1.0 - a) * lo + a * hi


def fingers(flex0, flex1, spread0=0.0, spread1=None, each=None):
    """Four fingers with the same (mcp, pip, dip) and an abduction pattern; `each` overrides per finger."""
    spread1 = spread0 if spread1 is None else spread1
    out = []
    for i in range(4):
        lo = (spread0 * SPREAD[i], *flex0)
        hi = (spread1 * SPREAD[i], *flex1)
        if each and i in each:
            lo, hi = each[i]
        out.append((tuple(lo), tuple(hi)))
    return tuple(out)


def T(j0, j1=None):
    return (tuple(j0), tuple(j0 if j1 is None else j1))


CURLED = ((1.5, 1.4, 1.1), (1.3, 1.2, 0.9))     # a finger folded out of the way
TYPES = (
    # ---------------------------------------------------------------- power (palm contact)
    GraspType("large_diameter", 1, "power", T((0.6, -1.75, 0.45, 0.35), (0.5, -1.6, 0.2, 0.15)),
              fingers((0.85, 0.8, 0.6), (0.5, 0.55, 0.4), 0.05), note="cylinder 9..5.5 cm across the palm"),
    GraspType("small_diameter", 2, "power", T((0.9, -1.9, 0.8, 0.7), (0.8, -1.8, 0.6, 0.5)),
              fingers((1.55, 1.45, 1.1), (1.25, 1.2, 0.9), 0.0), note="bar 1.2..3 cm, thumb wraps over the fingers"),
    GraspType("medium_wrap", 3, "power", T((0.7, -1.6, 0.6, 0.5), (0.6, -1.5, 0.45, 0.35)),
              fingers((1.15, 1.1, 0.85), (0.9, 0.9, 0.7), 0.05), note="cylinder 3..5 cm held diagonally"),
    GraspType("adducted_thumb", 4, "power", T((0.0, -0.7, 0.2, 0.1), (0.0, -0.5, 0.1, 0.05)),
              fingers((1.2, 1.1, 0.85), (0.9, 0.9, 0.7), 0.0), note="thumb lies beside the index, not opposed"),
    GraspType("light_tool", 5, "power", T((0.7, -1.7, 0.6, 0.45), (0.6, -1.6, 0.45, 0.3)),
              fingers((1.4, 1.3, 1.0), (1.2, 1.1, 0.8), 0.0,
                      each={0: ((0.0, 1.1, 0.9, 0.6), (0.0, 0.9, 0.7, 0.5))}),
              note="handle held in the fingers, index a little more open"),
    GraspType("power_disk", 10, "power", T((-0.2, -1.3, 0.35, 0.25), (-0.3, -1.1, 0.2, 0.1)),
              fingers((0.7, 0.6, 0.45), (0.45, 0.4, 0.3), 0.35, 0.5), note="lid 6..12 cm, fingers spread"),
    GraspType("power_sphere", 11, "power", T((0.5, -1.7, 0.55, 0.4), (0.4, -1.55, 0.3, 0.2)),
              fingers((0.95, 0.8, 0.6), (0.6, 0.55, 0.4), 0.25, 0.4), note="ball 5..10 cm in the palm"),
    GraspType("fixed_hook", 15, "power", T((0.0, -0.3, 0.1, 0.1)),
              fingers((0.3, 1.45, 1.1), (0.15, 1.2, 0.9), 0.0), note="handle hooked by the fingers, thumb idle"),
    GraspType("index_finger_extension", 17, "power", T((0.8, -1.8, 0.7, 0.6), (0.7, -1.7, 0.55, 0.45)),
              fingers((1.5, 1.4, 1.05), (1.25, 1.2, 0.9), 0.0,
                      each={0: ((0.0, 0.35, 0.15, 0.1), (0.0, 0.2, 0.1, 0.05))}),
              note="knife grip, index extended along the handle"),
    GraspType("extension_type", 18, "power", T((0.4, -1.75, 0.2, 0.1), (0.3, -1.6, 0.1, 0.05)),
              fingers((0.75, 0.25, 0.15), (0.5, 0.15, 0.1), 0.1), note="thick plate pressed between thumb and straight fingers"),
    GraspType("distal_type", 19, "power", T((0.3, -1.5, 0.5, 0.3), (0.2, -1.4, 0.35, 0.2)),
              fingers((0.9, 1.0, 0.5), (0.7, 0.8, 0.4), 0.0,
                      each={3: ((0.3, 1.3, 1.3, 1.0), (0.3, 1.1, 1.1, 0.8))}),
              note="scissors-like: distal segments do the work"),
    GraspType("sphere_4_finger", 26, "power", T((0.55, -1.7, 0.5, 0.4), (0.45, -1.55, 0.3, 0.2)),
              fingers((0.85, 0.75, 0.55), (0.55, 0.5, 0.35), 0.2, 0.3,
                      each={3: ((0.3, 1.2, 1.0, 0.8), (0.3, 1.0, 0.8, 0.6))}),
              note="ball on thumb, index, middle, ring; little off"),
    GraspType("sphere_3_finger", 28, "power", T((0.55, -1.7, 0.5, 0.4), (0.45, -1.55, 0.3, 0.2)),
              fingers((0.85, 0.75, 0.55), (0.55, 0.5, 0.35), 0.2, 0.3,
                      each={2: ((0.1, *CURLED[0]), (0.1, *CURLED[1])), 3: ((0.1, *CURLED[0]), (0.1, *CURLED[1]))}),
              note="ball on thumb, index, middle; ring and little folded"),
    GraspType("palmar", 30, "power", T((-0.3, -1.2, 0.2, 0.1), (-0.4, -1.0, 0.1, 0.05)),
              fingers((0.55, 0.3, 0.2), (0.35, 0.15, 0.1), 0.1), note="flat object pressed to the palm by flat fingers"),
    GraspType("ring", 31, "power", T((0.4, -1.6, 0.6, 0.5), (0.3, -1.5, 0.4, 0.3)),
              fingers((0.6, 0.5, 0.4), (0.4, 0.35, 0.25), 0.1,
                      each={0: ((0.0, 1.3, 1.0, 0.7), (0.0, 1.0, 0.8, 0.6))}),
              note="thumb and index ring around a cylinder, others loose"),
    # ---------------------------------------------------------------- intermediate (side opposition)
    GraspType("lateral", 16, "intermediate", T((0.0, -0.35, 0.45, 0.35), (0.0, -0.25, 0.3, 0.2)),
              fingers((1.3, 1.2, 0.8), (1.1, 1.0, 0.7), 0.0,
                      each={0: ((0.0, 1.0, 1.1, 0.7), (0.0, 0.85, 0.95, 0.6))}),
              note="key grip: thumb pad on the side of the index"),
    GraspType("adduction_grip", 23, "intermediate", T((0.2, -0.8, 0.3, 0.2)),
              fingers((0.4, 0.3, 0.2), (0.3, 0.2, 0.1), 0.0,
                      each={0: ((0.05, 0.35, 0.2, 0.1), (-0.2, 0.3, 0.15, 0.1)),
                            1: ((0.0, 0.35, 0.2, 0.1), (0.05, 0.3, 0.15, 0.1))}),
              note="cigarette grip: object between index and middle"),
    GraspType("lateral_tripod", 25, "intermediate", T((0.1, -0.5, 0.5, 0.4), (0.1, -0.4, 0.35, 0.25)),
              fingers((1.3, 1.25, 0.9), (1.1, 1.05, 0.75), 0.0,
                      each={0: ((0.0, 0.9, 1.0, 0.6), (0.0, 0.75, 0.85, 0.5)),
                            1: ((0.0, 1.0, 0.9, 0.6), (0.0, 0.85, 0.75, 0.5))}),
              note="thumb on the side of index, middle supports"),
    GraspType("stick", 29, "intermediate", T((0.1, -0.6, 0.3, 0.2), (0.1, -0.5, 0.2, 0.1)),
              fingers((0.9, 0.9, 0.6), (0.7, 0.7, 0.5), 0.0,
                      each={0: ((0.0, 0.6, 0.8, 0.5), (0.0, 0.5, 0.65, 0.4))}),
              note="stick held between index and thumb side, fingers loose"),
    GraspType("ventral", 32, "intermediate", T((0.0, -0.6, 0.3, 0.2), (0.0, -0.5, 0.2, 0.1)),
              fingers((1.3, 1.2, 0.9), (1.1, 1.0, 0.8), 0.0,
                      each={0: ((0.0, 0.6, 0.4, 0.2), (0.0, 0.45, 0.3, 0.15))}),
              note="rod along the index, fingers and thumb side press it"),
    GraspType("tripod_variation", 21, "intermediate", T((0.3, -1.0, 0.5, 0.4), (0.3, -0.9, 0.35, 0.25)),
              fingers((1.2, 1.1, 0.8), (1.0, 0.9, 0.7), 0.0,
                      each={0: ((0.0, 0.8, 0.7, 0.4), (0.0, 0.65, 0.55, 0.3)),
                            1: ((0.0, 0.9, 1.0, 0.7), (0.0, 0.75, 0.85, 0.6))}),
              note="chopstick-like: object on the side of middle, thumb and index on top"),
    # ---------------------------------------------------------------- precision (pad opposition, thumb by IK)
    GraspType("prismatic_4_finger", 6, "precision", T((0.3, -1.6, 0.3, 0.2)),
              fingers((1.3, 0.3, 0.2), (1.3, 0.3, 0.2), 0.0), oppose=("index", "middle", "ring", "little"),
              width=(0.02, 0.08), note="flat object between thumb and four finger pads"),
    GraspType("prismatic_3_finger", 7, "precision", T((0.3, -1.6, 0.3, 0.2)),
              fingers((1.3, 0.3, 0.2), (1.3, 0.3, 0.2), 0.0, each={3: ((0.1, *CURLED[0]), (0.1, *CURLED[1]))}),
              oppose=("index", "middle", "ring"), width=(0.02, 0.08), note="thumb against index, middle, ring"),
    GraspType("prismatic_2_finger", 8, "precision", T((0.3, -1.6, 0.3, 0.2)),
              fingers((1.3, 0.3, 0.2), (1.3, 0.3, 0.2), 0.0,
                      each={2: ((0.1, *CURLED[0]), (0.1, *CURLED[1])), 3: ((0.1, *CURLED[0]), (0.1, *CURLED[1]))}),
              oppose=("index", "middle"), width=(0.015, 0.07), note="thumb against index and middle"),
    GraspType("palmar_pinch", 9, "precision", T((0.2, -1.6, 0.3, 0.2)),
              fingers((1.3, 0.4, 0.3), (1.3, 0.4, 0.3), 0.0,
                      each={i: ((0.1 * SPREAD[i], 0.8, 0.6, 0.4), (0.1 * SPREAD[i], 0.6, 0.5, 0.3)) for i in (1, 2, 3)}),
              oppose=("index",), width=(0.005, 0.05), note="index pad against thumb pad"),
    GraspType("precision_disk", 12, "precision", T((0.3, -1.6, 0.3, 0.2)),
              fingers((1.1, 0.4, 0.3), (1.1, 0.4, 0.3), 0.5), oppose=("index", "middle", "ring", "little"),
              width=(0.05, 0.11), note="disk held at its rim by the spread finger pads"),
    GraspType("precision_sphere", 13, "precision", T((0.3, -1.6, 0.4, 0.3)),
              fingers((1.0, 0.6, 0.4), (1.0, 0.6, 0.4), 0.3), oppose=("index", "middle", "ring", "little"),
              width=(0.035, 0.09), note="ball held by curved finger pads"),
    GraspType("tripod", 14, "precision", T((0.3, -1.6, 0.4, 0.3)),
              fingers((1.1, 0.6, 0.4), (1.1, 0.6, 0.4), 0.1,
                      each={2: ((0.1, *CURLED[0]), (0.1, *CURLED[1])), 3: ((0.1, *CURLED[0]), (0.1, *CURLED[1]))}),
              oppose=("index", "middle"), width=(0.015, 0.06), note="thumb, index and middle pads"),
    GraspType("writing_tripod", 20, "precision", T((0.3, -1.5, 0.5, 0.4)),
              fingers((1.0, 0.8, 0.5), (1.0, 0.8, 0.5), 0.0,
                      each={1: ((0.0, 1.1, 1.0, 0.6), (0.0, 1.0, 0.9, 0.5)),
                            2: ((0.1, *CURLED[0]), (0.1, *CURLED[1])), 3: ((0.1, *CURLED[0]), (0.1, *CURLED[1]))}),
              oppose=("index",), width=(0.008, 0.02), note="pen between thumb and index, resting on middle"),
    GraspType("parallel_extension", 22, "precision", T((0.3, -1.6, 0.1, 0.05)),
              fingers((1.4, 0.1, 0.05), (1.4, 0.1, 0.05), 0.0), oppose=("index", "middle", "ring", "little"),
              width=(0.01, 0.06), note="straight fingers and thumb, thin object between"),
    GraspType("tip_pinch", 24, "precision", T((0.2, -1.6, 0.4, 0.3)),
              fingers((1.0, 0.9, 0.7), (1.0, 0.9, 0.7), 0.0,
                      each={i: ((0.1 * SPREAD[i], 1.0, 0.9, 0.6), (0.1 * SPREAD[i], 0.8, 0.7, 0.5)) for i in (1, 2, 3)}),
              oppose=("index",), width=(0.0, 0.03), note="fingertip of index against thumb tip"),
    GraspType("quadpod", 27, "precision", T((0.3, -1.6, 0.4, 0.3)),
              fingers((1.1, 0.6, 0.4), (1.1, 0.6, 0.4), 0.15, each={3: ((0.1, *CURLED[0]), (0.1, *CURLED[1]))}),
              oppose=("index", "middle", "ring"), width=(0.02, 0.07), note="thumb, index, middle, ring pads"),
    GraspType("inferior_pincer", 33, "precision", T((0.1, -1.5, 0.15, 0.1)),
              fingers((1.2, 0.7, 0.4), (1.2, 0.7, 0.4), 0.0,
                      each={i: ((0.1 * SPREAD[i], 0.9, 0.7, 0.5), (0.1 * SPREAD[i], 0.7, 0.5, 0.4)) for i in (1, 2, 3)}),
              oppose=("index",), width=(0.005, 0.04), note="extended thumb against the index pad"),
    # ---------------------------------------------------------------- not grasps: the approach postures
    GraspType("open_flat", 0, "open", T((0.0, -0.2, 0.05, 0.05), (0.0, -0.05, 0.0, 0.0)),
              fingers((0.1, 0.1, 0.05), (0.0, 0.0, 0.0), 0.0, 0.3), note="open hand before a grasp"),
    GraspType("pregrasp_splayed", 0, "open", T((0.3, -0.2, 0.1, 0.1), (0.3, -0.6, 0.1, 0.1)),
              fingers((0.15, 0.15, 0.1), (0.3, 0.3, 0.2), 0.3, 0.2), note="the robot's pre-grasp and nearby"),
)


class HandModel:
    """Forward kinematics of the hand's pads in the palm-link frame."""

    def __init__(self, robot: str = "default"):
        spec = load_robot(robot)
        self.model = robot_model(spec)
        self.joints = spec.hand.group.joints
        self.lower, self.upper = spec.hand.group.lower, spec.hand.group.upper
        self.base_inv = np.linalg.inv(self.model.link_pose(PALM_LINK))

    def pad(self, q: np.ndarray, finger: str) -> tuple[np.ndarray, np.ndarray, float]:
        link, off, normal, radius = PADS[finger]
        T = self.base_inv @ self.model.link_pose(link, dict(zip(self.joints, q)))
        return T[:3, :3] @ np.asarray(off) + T[:3, 3], T[:3, :3] @ np.asarray(normal), radius


def _free(fingers_: tuple[str, ...]) -> list[int]:
    """Thumb joints 0..3 and the three flexions of each opposing finger."""
    idx = [0, 1, 2, 3]
    for f in fingers_:
        i = FINGERS.index(f)
        idx += [4 * i + 1, 4 * i + 2, 4 * i + 3]
    return idx


def solve_opposition(hand: HandModel, q0: np.ndarray, fingers_: tuple[str, ...], width: float,
                     w_normal: float = 1.5, w_reg: float = 1.0) -> tuple[np.ndarray, float, float]:
    """Thumb + opposing-finger flexions: pads `width` apart through the object, anti-parallel, near q0.

    Returns the posture, the residual distance of the object points (m) and cos of the pads' normals.
    """
    free = _free(fingers_)

    def contact(q):
        cs, ns = [], []
        for f in fingers_:
            p, n, r = hand.pad(q, f)
            cs.append(p + (r + width / 2) * n)
            ns.append(n)
        c, nf = np.mean(cs, axis=0), np.mean(ns, axis=0)
        p, n, r = hand.pad(q, "thumb")
        return p + (r + width / 2) * n - c, n, nf / np.linalg.norm(nf)

    def residual(x):
        q = q0.copy()
        q[free] = x
        d, n, nf = contact(q)
        return np.r_[d / 0.01, w_normal * (n + nf), w_reg * (x - q0[free])]

    lo, hi = hand.lower[free], hand.upper[free]
    best = None
    for thumb in [q0[:4], (0.3, -1.57, 0.3, 0.3), (0.0, -1.3, 0.1, 0.1), (0.8, -1.2, 0.5, 0.5), (0.3, -1.9, 0.5, 0.5)]:
        x0 = q0[free].copy()
        x0[:4] = thumb
        sol = least_squares(residual, np.clip(x0, lo + 1e-6, hi - 1e-6), bounds=(lo, hi))
        if best is None or sol.cost < best.cost:
            best = sol
    q = q0.copy()
    q[free] = best.x
    d, n, nf = contact(q)
    return q, float(np.linalg.norm(d)), float(n @ nf)


def posture(g: GraspType, a: float) -> np.ndarray:
    """The authored (pre-IK) posture of grasp type g at aperture a."""
    q = np.zeros(20)
    q[:4] = lerp(g.thumb, a)
    for i, pair in enumerate(g.fingers):
        q[4 + 4 * i: 8 + 4 * i] = lerp(pair, a)
    return q


def build(hand: HandModel):
    """All postures: (name, type, aperture, q, comment)."""
    rows = []
    for g in TYPES:
        for a in APERTURES:
            q = posture(g, a)
            comment = f"Feix {g.feix} {g.category}" if g.feix else g.category
            if g.oppose:
                width = float(lerp(g.width, a))
                q, err, cos = solve_opposition(hand, q, g.oppose, width)
                comment += f", width {width * 100:.1f} cm, thumb vs {'+'.join(g.oppose)}: " \
                           f"miss {err * 1000:.1f} mm, pad normals cos {cos:.2f}"
            comment += f"; {g.note}" if g.note else ""
            q = np.round(np.clip(q, hand.lower, hand.upper), 2) + 0.0
            bad = np.flatnonzero((q < hand.lower - 1e-9) | (q > hand.upper + 1e-9))
            if bad.size:
                raise ValueError(f"{g.name} a={a}: joints {bad} outside the URDF limits")
            rows.append((f"{g.name}_{'sml'[APERTURES.index(a)]}", q, comment))
    return rows


def main() -> int:
    hand = HandModel()
    rows = build(hand)
    lines = [
        "# Grasp-taxonomy postures of the default robot's HX5-like hand (20 joints, radians), for `bgr synergy fit`.",
        "# Source: the 33 grasp types of Feix, Romero, Schmiedmayer, Dollar, Kragic, \"The GRASP Taxonomy of",
        "# Human Grasp Types\", IEEE Trans. Human-Machine Systems 46(1), 2016, authored in this hand's joint space",
        "# (not measured on people), each at three apertures: _s small, _m medium, _l large object; plus two",
        "# approach postures (open hand, pre-grasp). Precision types: the thumb and the opposing fingers' flexion",
        "# are solved by inverse kinematics of the default hand (bgr_hand.urdf) so that the pads face each other across an",
        "# object of the stated width. Generated by robots/default/make_postures.py; all within the URDF limits.",
        "# Joint order (hand.joints of robots/default.yaml): thumb j1 (turn about the palm normal), j2 (swing",
        "# from beside the palm, 0, through the palm normal, -pi/2), j3, j4 (curl); then index, middle, ring,",
        "# little: abduction (+ toward the little-finger side), MCP, PIP, DIP flexion.",
        "joints: [" + ", ".join(hand.joints) + "]",
        "postures:",
    ]
    for name, q, comment in rows:
        lines.append(f"  # {comment}")
        lines.append(f"  {name}: [" + ", ".join(f"{v:.2f}" for v in q) + "]")
    OUT.write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT} ({len(rows)} postures)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
