"""Per-body PhysX friction coefficients that reproduce MuJoCo's pair frictions (pure rules).

PhysX combines the coefficients of a contact pair by averaging them (its default combine mode;
SAPIEN does not expose another). MuJoCo, the reference, uses the object's friction for every
object contact (contact priority) and the larger coefficient for robot-table contacts. With one
object, one table and one robot per world there are three pairs and three per-body values:

    (b_o + b_t) / 2 = mu_o,   (b_o + b_r) / 2 = mu_o,   (b_r + b_t) / 2 = max(mu_t, mu_r)

so b_t = b_r = M and b_o = 2 mu_o - M, exact whenever 2 mu_o >= M. Below that, b_o would be
negative; the object pairs are kept exact and the robot-table pair gets 2 mu_o instead of M.
Static and dynamic friction are both set to these values (bgr has one sliding coefficient).
"""

from __future__ import annotations

from dataclasses import dataclass

ROBOT_FRICTION = 1.0   # friction of robot links: MuJoCo's default geom friction, as in the other backends


@dataclass(frozen=True)
class PhysxFriction:
    """Material coefficients of the object, the table and every robot link of one world."""

    object: float
    table: float
    robot: float


def mujoco_pair_frictions(object_friction: float, table_friction: float,
                          robot_friction: float = ROBOT_FRICTION) -> tuple[float, float, float]:
    """MuJoCo's (object-table, object-robot, robot-table) pair frictions."""
    return object_friction, object_friction, max(table_friction, robot_friction)


def physx_frictions(object_friction: float, table_friction: float,
                    robot_friction: float = ROBOT_FRICTION) -> PhysxFriction:
    """Per-body coefficients whose pairwise averages give `mujoco_pair_frictions` (object pairs always exact)."""
    if object_friction < 0 or table_friction < 0 or robot_friction < 0:
        raise ValueError(f"friction must be >= 0, got object {object_friction}, table {table_friction}, "
                         f"robot {robot_friction}")
    mu_o, _, m = mujoco_pair_frictions(float(object_friction), float(table_friction), float(robot_friction))
    x = min(m, 2.0 * mu_o)
    return PhysxFriction(object=2.0 * mu_o - x, table=x, robot=x)


def pair_friction(a: float, b: float) -> float:
    """The friction PhysX uses for a pair of materials (average combine mode)."""
    return 0.5 * (a + b)
