"""An object the hand may grasp: a primitive or a convex triangle mesh, with mass and friction."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal


Shape = Literal["box", "cylinder", "sphere", "capsule", "ellipsoid", "mesh"]

# Number of size parameters per shape (MuJoCo's conventions, shared by every backend):
#   box: half extents (x, y, z); cylinder, capsule: (radius, half length of the axis along z);
#   sphere: (radius,); ellipsoid: semi-axes (x, y, z); mesh: (uniform scale,) of the file's vertices.
SIZE_ARITY: dict[str, int] = {"box": 3, "cylinder": 2, "sphere": 1, "capsule": 2, "ellipsoid": 3, "mesh": 1}


@dataclass(frozen=True)
class ObjectSpec:
    """One rigid object in its canonical pose (resting on the table, z up), SI units."""

    name: str
    shape: Shape
    size: tuple[float, ...]
    mass: float = 0.1                 # kg
    friction: float = 1.0             # sliding friction coefficient
    mesh_file: Path | None = None     # shape == "mesh": any file trimesh reads; its convex hull collides
    rgba: tuple[float, float, float, float] = (0.8, 0.4, 0.2, 1.0)

    def __post_init__(self) -> None:
        if self.shape not in SIZE_ARITY:
            raise ValueError(f"object {self.name!r}: shape {self.shape!r} is not one of {sorted(SIZE_ARITY)}")
        if len(self.size) != SIZE_ARITY[self.shape]:
            raise ValueError(
                f"object {self.name!r}: shape {self.shape!r} needs {SIZE_ARITY[self.shape]} size values, got {len(self.size)}"
            )
        if any(s <= 0 for s in self.size) or self.mass <= 0 or self.friction < 0:
            raise ValueError(f"object {self.name!r}: sizes and mass must be > 0 and friction >= 0")
        if (self.shape == "mesh") != (self.mesh_file is not None):
            raise ValueError(f"object {self.name!r}: mesh_file is required for shape 'mesh' and only for it")

    def scaled(self, factor: float) -> "ObjectSpec":
        """The same object scaled uniformly by `factor`; mass scales with volume."""
        return replace(self, size=tuple(s * factor for s in self.size), mass=self.mass * factor**3)
