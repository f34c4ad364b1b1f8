"""PyBullet engine settings and the pure rules that map bgr's physics semantics onto Bullet's.

Bullet combines the coefficients of a contact pair by multiplying them (friction and restitution);
MuJoCo, the reference, uses the object's friction for every object contact (contact priority) and
the larger coefficient otherwise. With one object, one table and one robot per world there are
three pairs and three per-body coefficients, so the MuJoCo pair values can be reproduced exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Friction of every robot link when it touches anything but the object (MuJoCo's default geom friction;
# the composed URDF's <contact> friction is ignored by MuJoCo, so it is ignored here too).
ROBOT_FRICTION = 1.0

# A world is faulted when a joint or the object moves faster than this, or a state is not finite.
# Bullet clamps joint speeds (100 rad/s by default); the clamp is raised to MAX_JOINT_VELOCITY_CLAMP,
# well above the fault threshold, so that a diverging joint is seen rather than hidden (MuJoCo has none).
FAULT_JOINT_SPEED = 1.0e3        # rad/s (or m/s for prismatic joints)
FAULT_OBJECT_SPEED = 1.0e3       # m/s (an object knocked off the table free-falls: 10 s of fall is 98 m/s)
FAULT_OBJECT_SPIN = 1.0e3        # rad/s
MAX_JOINT_VELOCITY_CLAMP = 1.0e4

# A manifold point counts as a touch when the shapes overlap or the solver pushed them apart.
# Bullet also keeps points a fraction of a millimetre apart (speculative points); those are not touches.
CONTACT_DISTANCE = 0.0


@dataclass(frozen=True)
class BulletFriction:
    """Per-body Bullet friction coefficients whose pairwise products give the MuJoCo pair values."""

    object: float
    table: float
    robot: float


def mujoco_pair_frictions(object_friction: float, table_friction: float) -> tuple[float, float, float]:
    """MuJoCo's effective friction of the (object, table), (object, robot) and (robot, table) pairs.

    The object geom has contact priority, so its friction is used for all its contacts; the
    robot-table pair takes the larger of the two coefficients (MuJoCo's default combination).
    """
    return object_friction, object_friction, max(table_friction, ROBOT_FRICTION)


def bullet_frictions(object_friction: float, table_friction: float) -> BulletFriction:
    """Per-body coefficients b with b_o b_t = mu_ot, b_o b_r = mu_or, b_r b_t = mu_rt (Bullet multiplies)."""
    if object_friction < 0 or table_friction < 0:
        raise ValueError(f"friction must be >= 0, got object {object_friction}, table {table_friction}")
    ot, orb, rt = mujoco_pair_frictions(float(object_friction), float(table_friction))
    # rt >= ROBOT_FRICTION > 0, and ot == orb, so the solution is b_t = b_r = sqrt(rt), b_o = ot / sqrt(rt).
    if ot != orb:
        raise AssertionError("mujoco_pair_frictions: the object's two pair values must agree")
    root = float(np.sqrt(rt))
    return BulletFriction(object=ot / root, table=root, robot=root)


def bullet_restitution(restitution: float) -> float:
    """Per-body restitution whose pairwise product is `restitution` (Bullet multiplies the two)."""
    if not 0.0 <= restitution <= 1.0:
        raise ValueError(f"PhysicsSpec.restitution: expected a value in [0, 1], got {restitution}")
    return float(np.sqrt(restitution))


# PhysicsSpec.solver_iterations counts iterations of MuJoCo's Newton solver, which converges in a
# few of them. Bullet's projected Gauss-Seidel converges far more slowly on a light hand carried by a
# heavy arm: with 30 sweeps a finger pressed on the table by the arm stops following its servo (the
# solve ends with the finger's joint motors, limits and contacts unbalanced) and its distal joint
# buckles backwards through its limit; the joint trajectories stop changing from ~150 sweeps on
# (docs/engines.md). Each spec iteration is therefore PGS_SWEEPS_PER_ITERATION Bullet sweeps (210 by
# default); Bullet ends a solve early once its residual is below solverResidualThreshold.
PGS_SWEEPS_PER_ITERATION = 7


def engine_parameters(dt: float, solver_iterations: int) -> dict:
    """Keyword arguments of `setPhysicsEngineParameter` for one world.

    - fixedTimeStep = dt and numSubSteps = 0: one stepSimulation is one Bullet step of dt, so the
      joint commands computed before each call act for exactly one physics step;
    - numSolverIterations = PGS_SWEEPS_PER_ITERATION x the spec's iterations (see above);
    - useSplitImpulse = 0: every body here is a Bullet multibody, whose solver drops the split
      (position-only) correction of rows deeper than splitImpulsePenetrationThreshold instead of
      applying it, so with split impulses on a joint pushed more than 0.04 rad past its limit stays
      there for good; off, the Baumgarte (ERP) correction that shallower rows get applies to all;
    - enableConeFriction = 1: Bullet's implicit friction cone (the counterpart of MuJoCo's elliptic cones);
    - deterministicOverlappingPairs = 1: worlds given the same inputs give the same results.
    """
    if not dt > 0:
        raise ValueError(f"PhysicsSpec.dt: expected > 0, got {dt}")
    if int(solver_iterations) < 1:
        raise ValueError(f"PhysicsSpec.solver_iterations: expected >= 1, got {solver_iterations}")
    return dict(
        fixedTimeStep=float(dt),
        numSubSteps=0,
        numSolverIterations=PGS_SWEEPS_PER_ITERATION * int(solver_iterations),
        useSplitImpulse=0,
        enableConeFriction=1,
        deterministicOverlappingPairs=1,
    )
