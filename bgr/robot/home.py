"""Home posture by inverse kinematics: the arm joints that put the palm at the task's palm pose.

The task's palm pose is the default robot's palm pose at its home (the reference every shipped policy
and task was made with). Engine-free: damped least squares on `bgr.kinematics.palm_chain`, projected into
the joint limits shrunk by a margin, from the current home and seeded random starts. Of the converged
solutions, those with no arm link below the palm face deeper than the hand (bgr.robot.clearance) come
first, and among them the one farthest from its limits wins.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bgr.errors import BgrError
from bgr.geometry import quat_to_mat, rotvec_log
from bgr.kinematics import SerialChain, palm_chain
from bgr.robot.clearance import clearances
from bgr.robot.loader import load_robot
from bgr.robot.spec import RobotSpec

REFERENCE_ROBOT = "default"
POSITION_TOL = 1e-6        # m: a start has converged below this palm position error ...
ANGLE_TOL = 1e-6           # rad: ... and this palm rotation error


class HomeError(BgrError, ValueError):
    """No home posture reaches the palm pose within the joint limits less the margin."""


@dataclass(frozen=True)
class HomeSolution:
    """An arm home posture (rad, arm joint order) and how well it meets the target palm pose."""

    q: np.ndarray
    position_error: float      # m
    angle_error: float         # rad
    min_margin: float          # rad (m for prismatic joints): the smallest distance of a joint to a limit
    converged_starts: int      # of the starts tried
    low_links: tuple[str, ...] = ()   # arm links reaching below the palm face deeper than the hand (none: clear)


def reference_palm_pose() -> np.ndarray:
    """World pose (4x4) of the default robot's palm at its home: the task's palm pose."""
    ref = load_robot(REFERENCE_ROBOT)
    return palm_chain(ref).fk(ref.arm_home[None])[0]


def task_palm_pose(spec: RobotSpec) -> np.ndarray:
    """World pose (4x4) the robot's palm should have at home: its workspace's palm, else the task's."""
    ws = spec.workspace
    if ws is None or ws.palm_pos is None:
        return reference_palm_pose()
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = quat_to_mat(np.asarray(ws.palm_quat, dtype=float)), ws.palm_pos
    return T


def palm_pose_at(spec: RobotSpec, q_arm: np.ndarray | None = None) -> np.ndarray:
    """World pose (4x4) of a robot's palm frame at arm joints `q_arm` (default: its home)."""
    q = spec.arm_home if q_arm is None else np.asarray(q_arm, dtype=float)
    return palm_chain(spec).fk(q[None])[0]


def pose_errors(T: np.ndarray, target: np.ndarray) -> tuple[float, float]:
    """(position error m, rotation angle rad) between two 4x4 poses."""
    return (float(np.linalg.norm(target[:3, 3] - T[:3, 3])),
            float(np.linalg.norm(rotvec_log(target[:3, :3] @ T[:3, :3].T))))


def _descend(chain: SerialChain, q: np.ndarray, target: np.ndarray, lo: np.ndarray, hi: np.ndarray,
             iterations: int, damping: float) -> np.ndarray:
    """Damped least squares toward `target` from q, every step projected into [lo, hi]."""
    for _ in range(iterations):
        T, J = chain.fk_and_jacobian(q[None])
        err = np.concatenate([target[:3, 3] - T[0, :3, 3], rotvec_log(target[:3, :3] @ T[0, :3, :3].T)])
        if np.linalg.norm(err[:3]) < POSITION_TOL and np.linalg.norm(err[3:]) < ANGLE_TOL:
            break
        Jq = J[0]
        dq = Jq.T @ np.linalg.solve(Jq @ Jq.T + damping ** 2 * np.eye(6), err)
        step = np.linalg.norm(dq)
        if step > 0.5:                       # rad: keep each step in the linear range
            dq *= 0.5 / step
        q = np.clip(q + dq, lo, hi)
    return q


def solve_home(spec: RobotSpec, target: np.ndarray | None = None, margin: float = 0.2, starts: int = 24,
               seed: int = 0, iterations: int = 300, damping: float = 1e-3) -> HomeSolution:
    """Arm joints putting `spec`'s palm at `target` (4x4 world pose; default: task_palm_pose(spec)),
    every joint at least `margin` from its limits.

    Starts: the spec's own home (projected into the margin box) and `starts - 1` seeded uniform draws
    in it. Raises HomeError (naming the best error found) when no start converges.
    """
    if not margin >= 0:
        raise HomeError(f"--margin: expected a number >= 0, got {margin}")
    target = task_palm_pose(spec) if target is None else np.asarray(target, dtype=float)
    lo, hi = spec.arm.lower + margin, spec.arm.upper - margin
    narrow = [j for j, a, b in zip(spec.arm.joints, lo, hi) if not a < b]
    if narrow:
        raise HomeError(f"--margin {margin:g}: joints {narrow} have a range narrower than twice the margin")
    chain = palm_chain(spec)
    rng = np.random.default_rng(seed)
    candidates = [np.clip(spec.arm_home, lo, hi)] + [rng.uniform(lo, hi) for _ in range(max(starts, 1) - 1)]
    best, best_err, converged = None, (np.inf, np.inf), 0
    for q0 in candidates:
        q = _descend(chain, q0, target, lo, hi, iterations, damping)
        pos, ang = pose_errors(chain.fk(q[None])[0], target)
        if pos < 10 * POSITION_TOL and ang < 10 * ANGLE_TOL:
            converged += 1
            m = float(np.min(np.minimum(q - spec.arm.lower, spec.arm.upper - q)))
            low = tuple(c.link for c in clearances(spec, q)[1] if c.warn)
            if best is None or (len(low), -m) < (len(best.low_links), -best.min_margin):
                best = HomeSolution(q, pos, ang, m, 0, low)
        elif pos + ang < sum(best_err):
            best_err = (pos, ang)
    if best is None:
        raise HomeError(f"{spec.source}: no home reaches the palm pose with every joint {margin:g} from its limits "
                        f"({len(candidates)} starts; closest: {1000 * best_err[0]:.1f} mm, "
                        f"{np.degrees(best_err[1]):.1f} deg); move the mount, or lower --margin")
    return HomeSolution(best.q, best.position_error, best.angle_error, best.min_margin, converged, best.low_links)
