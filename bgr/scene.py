"""What a backend builds: a robot (optional), a table and one object per world, and physics options."""

from __future__ import annotations

from dataclasses import dataclass

from bgr.objects.spec import ObjectSpec
from bgr.robot.spec import RobotSpec


@dataclass(frozen=True)
class TableSpec:
    """A static box whose top face passes through `top_center`, tilted by `pitch` about world y."""

    top_center: tuple[float, float, float] = (0.55, 0.0, 0.0)
    half_extents: tuple[float, float, float] = (0.45, 0.6, 0.025)
    pitch: float = 0.0          # rad; nonzero only for incline tests
    friction: float = 1.0


@dataclass(frozen=True)
class PhysicsSpec:
    """Engine-independent physics options; engines map them to their nearest equivalent."""

    dt: float = 0.004                            # s, physics step (the paper's 250 Hz)
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    solver_iterations: int = 30
    restitution: float = 0.0
    # MuJoCo contact model: elliptic cones with a high impratio keep objects from slipping
    # out during a lift (see docs/engines.md); other engines ignore these two.
    mujoco_cone: str = "elliptic"
    mujoco_impratio: float = 10.0
    # MuJoCo contact softness, set on every geom: solref (timeconst s, dampratio) and solimp
    # (dmin, dmax, width m, midpoint, power). MuJoCo's defaults, (0.02, 1) and (0.9, 0.95, ...),
    # let a light object under the hand's push sink ~6 mm; these (timeconst 2 dt, impedance
    # 0.99-0.999) keep it within ~0.2 mm, closer to the rigid contacts of Bullet and PhysX
    # (docs/engines.md, "Scripted baseline"). Other engines ignore them.
    mujoco_contact_solref: tuple[float, float] = (0.008, 1.0)
    mujoco_contact_solimp: tuple[float, float, float, float, float] = (0.99, 0.999, 0.001, 0.5, 2.0)


@dataclass(frozen=True)
class SceneSpec:
    """The scene of every world. World i starts with `objects[i % len(objects)]`."""

    robot: RobotSpec | None
    objects: tuple[ObjectSpec, ...]
    table: TableSpec = TableSpec()
    physics: PhysicsSpec = PhysicsSpec()

    def __post_init__(self) -> None:
        if not self.objects:
            raise ValueError("SceneSpec.objects: expected at least one object")
