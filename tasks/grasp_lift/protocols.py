"""The paper's evaluation protocols as small pure pieces: episode plans, seeds, the dynamic move, the workspace grid.

- static: episode e grasps object e mod K at a random spot of the training box (30 s window).
- dynamic: the 10 most nearly spherical objects of the set; at `move_at_s` after the start (the arm
  is reaching, nothing is engaged yet) the object is teleported to another random spot of the
  training box at least `min_move` away; the object estimate, hence the arm's reach target, follows.
- workspace: a grid of spawn positions (cell centres) over an extent that covers the training box
  and the table around it, the same objects spread over the set in every cell; success per cell,
  mean over the cells outside the box.

Every episode draws its randomness from its own generator, `episode_rng(seed, key)`, so an
episode's draw never depends on how many worlds run at once or in which order episodes finish.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from bgr.errors import UsageError
from bgr.objects.library import object_set
from bgr.objects.mesh import object_extent, object_volume
from bgr.objects.spec import ObjectSpec
from bgr.tasks.grasp_lift.config import GraspLiftConfig
from bgr.tasks.grasp_lift.randomization import EpisodeDraw, draw_episodes

TASKS = ("static", "dynamic", "workspace")
SPHERE_FILL = np.pi / 6.0     # volume of a sphere (or any ellipsoid) over that of its bounding box


def episode_rng(seed: int, key: int, stream: int = 0) -> np.random.Generator:
    """The generator of episode `key` of an evaluation seeded `seed`; stream 1 is the dynamic move."""
    return np.random.default_rng([int(seed), int(key), int(stream)])


# ------------------------------------------------------------------ plans
@dataclass(frozen=True)
class EpisodePlan:
    """What every episode of an evaluation runs, as arrays of one row per episode.

    object_index: into the evaluation's object tuple; draw_key: the key of `episode_rng` (the episode
    number; for the workspace the number within its cell, so every cell sees the same draws);
    spawn_x/spawn_y: (E, 2) spawn ranges; cell: workspace cell or -1.
    """

    object_index: np.ndarray
    draw_key: np.ndarray
    spawn_x: np.ndarray
    spawn_y: np.ndarray
    cell: np.ndarray

    def __len__(self) -> int:
        return len(self.object_index)


def static_plan(episodes: int, num_objects: int, spawn_x, spawn_y) -> EpisodePlan:
    """Episode e: object e mod K, spawned uniformly in the training box."""
    if episodes < 1 or num_objects < 1:
        raise ValueError(f"static_plan: need episodes >= 1 and objects >= 1, got {episodes}, {num_objects}")
    e = np.arange(episodes)
    return EpisodePlan(e % num_objects, e, np.tile(np.asarray(spawn_x, float), (episodes, 1)),
                       np.tile(np.asarray(spawn_y, float), (episodes, 1)), np.full(episodes, -1))


def cell_objects(episodes_per_cell: int, num_objects: int) -> np.ndarray:
    """Objects of a cell's episodes j = 0..E-1: spread evenly over the set (floor(j K / E)) when E <= K, else j mod K."""
    j = np.arange(episodes_per_cell)
    return (j * num_objects) // episodes_per_cell if episodes_per_cell <= num_objects else j % num_objects


def workspace_plan(grid: "WorkspaceGrid", episodes_per_cell: int, num_objects: int) -> EpisodePlan:
    """`episodes_per_cell` episodes in every cell, the same objects (`cell_objects`) and draw keys j in each."""
    if episodes_per_cell < 1:
        raise ValueError(f"workspace: episodes per cell must be >= 1, got {episodes_per_cell}")
    c = grid.centres()
    cells = np.repeat(np.arange(len(c)), episodes_per_cell)
    j = np.tile(np.arange(episodes_per_cell), len(c))
    obj = np.tile(cell_objects(episodes_per_cell, num_objects), len(c))
    xy = c[cells]
    return EpisodePlan(obj, j, np.stack([xy[:, 0], xy[:, 0]], 1), np.stack([xy[:, 1], xy[:, 1]], 1), cells)


def chunks(plan: EpisodePlan, max_objects: int) -> list[np.ndarray]:
    """Consecutive runs of plan rows that use at most `max_objects` distinct objects (one env each)."""
    if max_objects < 1:
        raise ValueError(f"chunks: max_objects must be >= 1, got {max_objects}")
    out, start, seen = [], 0, set()
    for i, k in enumerate(plan.object_index.tolist()):
        if k not in seen and len(seen) == max_objects:
            out.append(np.arange(start, i))
            start, seen = i, set()
        seen.add(k)
    out.append(np.arange(start, len(plan)))
    return out


# ------------------------------------------------------------------ dynamic
@dataclass(frozen=True)
class DynamicProtocol:
    """When and how far the object moves, and how many near-spherical objects take part.

    move_at_s = 0.5 s: the method is running (arm moving off home, hand in the pre-grasp posture)
    and no world has engaged yet (the default robot engages 0.76-1.1 s after the start), so the
    reach target can still follow; the run reports how many worlds had engaged before the move.
    """

    move_at_s: float = 0.5
    min_move: float = 0.05
    num_objects: int = 10

    def __post_init__(self) -> None:
        if not self.move_at_s > 0:
            raise ValueError(f"DynamicProtocol.move_at_s: must be > 0, got {self.move_at_s}")
        if not self.min_move >= 0:
            raise ValueError(f"DynamicProtocol.min_move: must be >= 0, got {self.min_move}")
        if self.num_objects < 1:
            raise ValueError(f"DynamicProtocol.num_objects: must be >= 1, got {self.num_objects}")


def draw_move(rng: np.random.Generator, start_xy, box_x, box_y, min_dist: float, tries: int = 10000) -> np.ndarray:
    """A uniform spot of the box at least `min_dist` from `start_xy` (rejection sampling), shape (2,)."""
    lo = np.array([box_x[0], box_y[0]], float)
    hi = np.array([box_x[1], box_y[1]], float)
    start = np.asarray(start_xy, float)
    for _ in range(tries):
        p = rng.uniform(lo, hi)
        if np.linalg.norm(p - start) >= min_dist:
            return p
    raise ValueError(f"dynamic move: no spot of the box x {tuple(box_x)}, y {tuple(box_y)} lies {min_dist} m "
                     f"from {tuple(start)}")


def roundness(spec: ObjectSpec) -> float:
    """How nearly spherical an object is, in (0, 1]: 1 for a sphere.

    The product of its extents ratio (smallest over largest side of the bounding box: 1 for a
    sphere and a cube) and how ellipsoid-like its volume is (pi/6 of the box for any ellipsoid,
    more for boxes and cylinders, less for wedges; the ratio of the smaller to the larger of the two
    fills), so a cube (0.52) ranks below an ellipsoid of axes 3:2:2 (0.67).
    """
    ext = np.asarray(object_extent(spec), float)
    ratio = float(ext.min() / ext.max())
    fill = float(object_volume(spec) / np.prod(ext))
    return ratio * min(fill, SPHERE_FILL) / max(fill, SPHERE_FILL)


# Curated dynamic-protocol objects of a built-in set (the YCB fruit and balls the paper implies).
CURATED_SPHERICAL = {"ycb-proxy": "ycb-spherical"}
GRASPABLE_EXTENT = (0.03, 0.12)     # m, largest side of the objects the dynamic protocol may pick


def near_spherical(objects: tuple[ObjectSpec, ...], count: int = 10,
                   extent: tuple[float, float] = GRASPABLE_EXTENT) -> tuple[ObjectSpec, ...]:
    """The `count` most nearly spherical objects (by `roundness`, ties by name) whose largest side lies in `extent`."""
    sizes = [float(np.max(object_extent(o))) for o in objects]
    pool = [i for i, s in enumerate(sizes) if extent[0] <= s <= extent[1]]
    if len(pool) < count:
        raise ValueError(f"dynamic protocol: needs {count} objects of {extent[0]}-{extent[1]} m, "
                         f"the object set has {len(pool)} of {len(objects)}")
    order = sorted(pool, key=lambda i: (-round(roundness(objects[i]), 6), objects[i].name))
    return tuple(objects[i] for i in order[:count])


def dynamic_objects(name: str, objects: tuple[ObjectSpec, ...], count: int = 10) -> tuple[ObjectSpec, ...]:
    """The dynamic protocol's objects of set `name`: its curated list if it has one, else `near_spherical`."""
    if name in CURATED_SPHERICAL and count == 10:
        return tuple(object_set(CURATED_SPHERICAL[name]))
    return near_spherical(objects, count)


# ------------------------------------------------------------------ workspace
@dataclass(frozen=True)
class WorkspaceGrid:
    """nx x ny cells tiling x_range x y_range (table metres, robot base frame); spawns at cell centres."""

    nx: int = 7
    ny: int = 7
    x_range: tuple[float, float] = (0.30, 0.75)
    y_range: tuple[float, float] = (-0.30, 0.30)

    def __post_init__(self) -> None:
        if self.nx < 1 or self.ny < 1:
            raise UsageError(f"--grid: expected NX,NY >= 1, got {self.nx},{self.ny}")
        if not (self.x_range[0] < self.x_range[1] and self.y_range[0] < self.y_range[1]):
            raise UsageError(f"--extent: expected XMIN < XMAX and YMIN < YMAX, got {self.x_range}, {self.y_range}")

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates along x (nx,) and y (ny,)."""
        (x0, x1), (y0, y1) = self.x_range, self.y_range
        return (x0 + (np.arange(self.nx) + 0.5) * (x1 - x0) / self.nx,
                y0 + (np.arange(self.ny) + 0.5) * (y1 - y0) / self.ny)

    def centres(self) -> np.ndarray:
        """(nx * ny, 2) cell centres, x fastest: cell c = iy * nx + ix."""
        x, y = self.axes()
        gx, gy = np.meshgrid(x, y)
        return np.stack([gx.ravel(), gy.ravel()], axis=1)

    def inside(self, box_x, box_y) -> np.ndarray:
        """(nx * ny,) bool: cell centre inside the (closed) training box."""
        c = self.centres()
        return ((c[:, 0] >= box_x[0]) & (c[:, 0] <= box_x[1]) & (c[:, 1] >= box_y[0]) & (c[:, 1] <= box_y[1]))


def cell_success(outcomes, num_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-cell success rate (NaN where no valid episode) and valid-episode counts, over fault-free episodes."""
    wins, counts = np.zeros(num_cells), np.zeros(num_cells, dtype=np.int64)
    for o in outcomes:
        if o.physics_fault:
            continue
        if not 0 <= o.cell < num_cells:
            raise ValueError(f"workspace: episode {o.episode} has cell {o.cell}, expected 0..{num_cells - 1}")
        counts[o.cell] += 1
        wins[o.cell] += o.success
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, wins / np.maximum(counts, 1), np.nan), counts


def workspace_figures(outcomes, grid: WorkspaceGrid, box_x, box_y) -> dict:
    """Success per cell and its means inside and outside the training box (cells weigh equally)."""
    rate, counts = cell_success(outcomes, grid.nx * grid.ny)
    inside = grid.inside(box_x, box_y)

    def mean(mask):
        v = rate[mask & (counts > 0)]
        return float(v.mean()) if len(v) else None

    return {
        "grid": {"nx": grid.nx, "ny": grid.ny, "x_range": list(grid.x_range), "y_range": list(grid.y_range)},
        "training_box": {"x": list(box_x), "y": list(box_y)},
        "cell_centres": grid.centres().tolist(),
        "cell_inside_box": inside.tolist(),
        "cell_success": [None if np.isnan(r) else float(r) for r in rate],
        "cell_episodes": counts.tolist(),
        "success_inside_box": mean(inside),
        "success_outside_box": mean(~inside),
    }


def planned_draw(plan: EpisodePlan, row: int, cfg: GraspLiftConfig, seed: int, num_objects: int,
                 local_index: int) -> EpisodeDraw:
    """The draw of plan row `row` (its own `episode_rng`), for a scene of `num_objects` where its object is `local_index`."""
    c = replace(cfg, spawn_x=tuple(plan.spawn_x[row]), spawn_y=tuple(plan.spawn_y[row]))
    return draw_episodes(episode_rng(seed, plan.draw_key[row]), 1, num_objects, c, np.array([local_index]))
