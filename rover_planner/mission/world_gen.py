"""Generated worlds: a base mission plus hidden obstacles placed at random in its free space, from a seed.

A sweep asks how a planner fares over many worlds, not on one hand-drawn map. Each world is the base
mission with `count` obstacles added to its `world:` only (the planner is not told of them: they are
what the lidar finds), each of a shape drawn from `shapes` at a place drawn uniformly from the map. An
obstacle is kept only when it lies wholly in free space of the world so far, keeps `keep_out` cells
(Chebyshev) from the start and every goal (so never on them, nor on the rover's first move), and
leaves every goal reachable from the one before for the rover's footprint; otherwise it is drawn
again. The same mission, recipe and index give the same world on any machine (numpy's PCG64).

Shapes, in cells: `("rect", (w, h))` an axis-aligned box of w x h cells (turned 90 degrees half the
time), `("circle", r)` a disc of radius r around a cell centre, `("segment", length)` a wall of that
length, horizontal, vertical or diagonal.

Example:
    >>> from rover_planner.mission.schema import parse_mission
    >>> m = parse_mission("origin: {lat: 0, lon: 0}\\nmap: {size: [10, 10], resolution: 1.0}\\n"
    ...                   "start: [0, 0]\\ngoal: [9, 9]\\n", "m.yaml")
    >>> recipe = WorldRecipe(count=3, shapes=(("rect", (2, 1)),), seed=7)
    >>> world = hidden_obstacles(m, recipe, 0)
    >>> len(world), world == hidden_obstacles(m, recipe, 0), world != hidden_obstacles(m, recipe, 1)
    (3, True, True)
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np

from rover_planner.common.errors import MissionError
from rover_planner.mission.schema import Mission
from rover_planner.planning.grid import inflate
from rover_planner.planning.shapes import circle_mask, rect_mask, segment_mask

SHAPES = ("rect", "circle", "segment")
TRIES = 500  # draws per obstacle before the world is declared too full
_DIRECTIONS = ((1, 0), (0, 1), (1, 1), (1, -1))

Shape = tuple[str, Any]


@dataclass(frozen=True)
class WorldRecipe:
    """How a generated world's hidden obstacles are drawn (every field is a spec field, docs/sweep.md)."""

    count: int
    shapes: tuple[Shape, ...]
    seed: int = 0
    keep_out: int = 1


def _draw(rng: np.random.Generator, shape: Shape, width: int, height: int) -> dict[str, Any]:
    """One obstacle of `shape` at a random place, as a mission file's shape."""
    kind, size = shape
    x, y = int(rng.integers(width)), int(rng.integers(height))
    if kind == "rect":
        w, h = size if rng.integers(2) == 0 else size[::-1]
        return {"rect": [[x, y], [x + int(w) - 1, y + int(h) - 1]]}
    if kind == "circle":
        return {"circle": {"center": [x, y], "radius": float(size)}}
    dx, dy = _DIRECTIONS[int(rng.integers(len(_DIRECTIONS)))]
    steps = round(size / np.hypot(dx, dy))
    return {"segment": [[x, y], [x + dx * steps, y + dy * steps]]}


def _mask(item: dict[str, Any], shape: tuple[int, int]) -> np.ndarray:
    (kind, value), = item.items()
    if kind == "rect":
        return rect_mask(shape, tuple(value[0]), tuple(value[1]))
    if kind == "circle":
        return circle_mask(shape, tuple(value["center"]), value["radius"])
    return segment_mask(shape, tuple(value[0]), tuple(value[1]))


def _inside(item: dict[str, Any], width: int, height: int) -> bool:
    """Whether the shape lies on the map: one cut off by the edge would be smaller than asked."""
    (kind, value), = item.items()
    if kind == "circle":
        (x, y), r = value["center"], value["radius"]
        return r <= x <= width - 1 - r and r <= y <= height - 1 - r
    return all(0 <= px < width and 0 <= py < height for px, py in value)


def reachable(free: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Whether cell `b` can be reached from `a` by 4-connected moves over `free[y, x]` cells (breadth-first;
    4-connected, so that no world relies on a diagonal squeeze an 8-connected planner may refuse).

    >>> free = np.ones((3, 3), bool); free[1, :] = False
    >>> reachable(free, (0, 0), (2, 2)), reachable(free, (0, 0), (2, 0))
    (False, True)
    """
    if not (free[a[1], a[0]] and free[b[1], b[0]]):
        return False
    h, w = free.shape
    seen = np.zeros_like(free)
    seen[a[1], a[0]] = True
    todo = deque([a])
    while todo:
        x, y = todo.popleft()
        if (x, y) == b:
            return True
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            nx, ny = x + dx, y + dy
            if 0 <= nx < w and 0 <= ny < h and free[ny, nx] and not seen[ny, nx]:
                seen[ny, nx] = True
                todo.append((nx, ny))
    return False


def hidden_obstacles(mission: Mission, recipe: WorldRecipe, index: int) -> list[dict[str, Any]]:
    """World `index`'s hidden obstacles for `mission`, as mission-file shapes (raises MissionError when the
    map has no room for them)."""
    rng = np.random.default_rng([recipe.seed, index])
    h, w = mission.world.blocked.shape
    blocked = mission.world.blocked.copy()
    keep = np.zeros_like(blocked)
    k = recipe.keep_out
    for x, y in [mission.start, *mission.goals]:
        keep[max(y - k, 0):y + k + 1, max(x - k, 0):x + k + 1] = True
    radius = mission.vehicle.radius_m / mission.grid.resolution
    stops = [mission.start, *mission.goals]
    out: list[dict[str, Any]] = []
    for n in range(recipe.count):
        for _ in range(TRIES):
            item = _draw(rng, recipe.shapes[int(rng.integers(len(recipe.shapes)))], w, h)
            if not _inside(item, w, h):
                continue
            mask = _mask(item, blocked.shape)
            if (mask & (blocked | keep)).any():
                continue
            free = ~inflate(blocked | mask, radius, edge=False)  # where obstacles may go, by cells alone
            if all(reachable(free, a, b) for a, b in pairwise(stops)):
                blocked |= mask
                out.append(item)
                break
        else:
            raise MissionError(mission.source, "generate", f"world {index}",
                               f"no room for hidden obstacle {n + 1} of {recipe.count} after {TRIES} draws")
    return out


def _absolute_files(section: Any, base: Path) -> Any:
    """A map/world section with its `file` (or `mission`, another mission's map) made absolute: the generated
    mission is written elsewhere."""
    if not isinstance(section, dict):
        return section
    return {**section, **{k: str((base / section[k]).resolve()) for k in ("file", "mission")
                          if isinstance(section.get(k), str)}}


def mission_document(base: dict[str, Any], base_dir: Path, hidden: list[dict[str, Any]],
                     planner: dict[str, Any] | None = None) -> dict[str, Any]:
    """The base mission file's document with `hidden` added to its world and `planner` fields set.

    >>> mission_document({"map": {"size": [4, 4]}}, Path("/m"), [{"rect": [[1, 1], [1, 2]]}], {"connectivity": 8})
    {'map': {'size': [4, 4]}, 'world': {'obstacles': [{'rect': [[1, 1], [1, 2]]}]}, 'planner': {'connectivity': 8}}
    """
    doc = dict(base)
    doc["map"] = _absolute_files(doc.get("map"), base_dir)
    if hidden or "world" in doc:
        world = dict(_absolute_files(doc.get("world") or {}, base_dir))
        world["obstacles"] = [*world.get("obstacles", []), *hidden]
        doc["world"] = world
    if planner:
        doc["planner"] = {**(doc.get("planner") or {}), **planner}
    return doc
