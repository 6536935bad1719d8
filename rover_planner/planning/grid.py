"""The occupancy grid the planner searches: a boolean array and its cell size.

`blocked[y, x]` is True where the rover may not be; row y = 0 is the southern
edge, so cell (x, y) reads like the paper's figures (x east, y north).

Example:
    >>> g = GridMap.empty(4, 3, resolution=0.5)
    >>> g.width, g.height, g.is_free(3, 2)
    (4, 3, True)
    >>> int(inflate(np.eye(3, dtype=bool), radius_cells=0.6, edge=False).sum())
    7
    >>> inflate(np.zeros((3, 3), dtype=bool), radius_cells=0.6).astype(int).tolist()   # the edge is an obstacle
    [[1, 1, 1], [1, 0, 1], [1, 1, 1]]
    >>> pillar = np.zeros((7, 7), dtype=bool); pillar[3, 3] = True
    >>> margin_cost(pillar, radius_cells=1.0, margin_cells=2.0, weight=4.0)[3].tolist()   # the middle row
    [4.0, 3.0, 4.0, 0.0, 4.0, 3.0, 4.0]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_CELLS = 64_000_000  # 8000 x 8000: beyond this a map is almost surely a mistake


@dataclass(frozen=True)
class GridMap:
    """An occupancy grid: `blocked[y, x]` with row 0 at the south, `resolution` metres per cell."""

    blocked: np.ndarray
    resolution: float

    @classmethod
    def empty(cls, width: int, height: int, resolution: float = 1.0) -> GridMap:
        """An obstacle-free map of `width` x `height` cells."""
        return cls(np.zeros((height, width), dtype=bool), resolution)

    @property
    def width(self) -> int:
        return int(self.blocked.shape[1])

    @property
    def height(self) -> int:
        return int(self.blocked.shape[0])

    def contains(self, x: int, y: int) -> bool:
        """Whether cell (x, y) lies on the map."""
        return 0 <= x < self.width and 0 <= y < self.height

    def is_free(self, x: int, y: int) -> bool:
        """Whether cell (x, y) lies on the map and is not blocked."""
        return self.contains(x, y) and not bool(self.blocked[y, x])

    def with_blocked(self, blocked: np.ndarray) -> GridMap:
        """The same map geometry with another occupancy array."""
        return GridMap(blocked, self.resolution)


def _gap(ox: int, oy: int) -> float:
    """Distance from a cell centre to the nearest point of the square offset by (ox, oy), in cells."""
    return float(np.hypot(max(abs(ox) - 0.5, 0.0), max(abs(oy) - 0.5, 0.0)))


def inflate(blocked: np.ndarray, radius_cells: float, edge: bool = True) -> np.ndarray:
    """Block every cell whose centre lies closer than `radius_cells` to a blocked cell, or with `edge` to
    the map's edge: what lies beyond it is unknown, and the rover must not leave the map (the simulator
    counts that a collision, as it does running into a wall).

    A rover of that radius centred on a free cell then cannot touch an obstacle.
    """
    if radius_cells <= 0 or not (edge or blocked.any()):
        return blocked.copy()
    r = int(np.ceil(radius_cells + 0.5))
    pad = r if edge else 0
    src_all = np.pad(blocked, pad, constant_values=True) if pad else blocked
    out = src_all.copy()
    h, w = src_all.shape
    for oy in range(-r, r + 1):
        for ox in range(-r, r + 1):
            gap = _gap(ox, oy)
            if (ox, oy) == (0, 0) or gap >= radius_cells:
                continue
            src = src_all[max(0, -oy) : h - max(0, oy), max(0, -ox) : w - max(0, ox)]
            out[max(0, oy) : h - max(0, -oy), max(0, ox) : w - max(0, -ox)] |= src
    return out[pad : h - pad, pad : w - pad] if pad else out


def margin_cost(blocked: np.ndarray, radius_cells: float, margin_cells: float, weight: float) -> np.ndarray:
    """The soft margin beyond the inflation, as Nav2's inflation layer has: `weight` for a cell whose
    centre is `radius_cells` or less from an obstacle, falling linearly to 0 at `radius_cells + margin_cells`.

    A search that pays it on entering each cell keeps routes down the middle of an aisle, out of reach
    of the vehicle's tracking error, yet still squeezes through a passage where there is no other way.
    """
    cost = np.zeros(blocked.shape)
    outer = radius_cells + margin_cells
    r = int(np.ceil(outer + 0.5))
    near = [(ox, oy, g) for oy in range(-r, r + 1) for ox in range(-r, r + 1)
            if (ox, oy) != (0, 0) and (g := _gap(ox, oy)) < outer]
    if margin_cells <= 0 or weight <= 0 or not near:
        return cost  # no cell centre lies in the margin (e.g. 1 m cells, a margin under half a cell)
    padded = np.pad(blocked, r, constant_values=True)  # the map's edge is an obstacle, as inflate() says
    nearest = np.full(padded.shape, np.inf)
    h, w = padded.shape
    for ox, oy, gap in near:
        src = padded[max(0, -oy) : h - max(0, oy), max(0, -ox) : w - max(0, ox)]
        view = nearest[max(0, oy) : h - max(0, -oy), max(0, ox) : w - max(0, -ox)]
        np.minimum(view, np.where(src, gap, np.inf), out=view)
    nearest = nearest[r:-r, r:-r]
    inside = nearest < outer
    cost[inside] = weight * np.clip((outer - nearest[inside]) / margin_cells, 0.0, 1.0)
    cost[blocked] = 0.0
    return cost
