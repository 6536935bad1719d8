"""Exact clearance between a swept convex shape (a segment, a triangle) and a grid's obstacle cells.

The rover sweeps a straight leg or cuts a corner; what it sweeps clears the obstacles when no
blocked cell's square comes within the rover's radius of it. Two disjoint convex polygons are
nearest at a vertex of one of them, so the test is exact, not sampled: a separating-axis test for
overlap, then vertex-to-square and corner-to-edge distances. Shapes are in metres east/north of
the map's south-west corner, as cell (x, y) covers [x r, (x + 1) r] x [y r, (y + 1) r]. Compiled
with numba (as the search is): route mending asks this thousands of times per plan.

Example:
    >>> import numpy as np
    >>> blocked = np.zeros((5, 5), dtype=bool)
    >>> blocked[2, 2] = True  # the square [2, 3] x [2, 3] at 1 m cells
    >>> clearance(np.array([[0.5, 0.5], [4.5, 0.5]]), blocked, 1.0, 5.0)  # a leg 1.5 m below it
    1.5
    >>> clearance(np.array([[0.5, 0.5], [4.5, 0.5]]), blocked, 1.0, 1.0)  # looked for within 1 m only
    1.0
    >>> clearance(np.array([[0.5, 4.5], [4.5, 4.5], [4.5, 0.5]]), blocked, 1.0, 5.0)  # a triangle over it
    0.0
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _segment_distance(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    ex, ey = bx - ax, by - ay
    length2 = ex * ex + ey * ey
    t = 0.0 if length2 < 1e-18 else min(max(((px - ax) * ex + (py - ay) * ey) / length2, 0.0), 1.0)
    return math.hypot(px - (ax + t * ex), py - (ay + t * ey))


@njit(cache=True)
def _separated(shape: np.ndarray, edges: int, x0: float, y0: float, x1: float, y1: float) -> bool:
    """Whether an axis separates the shape from the square [x0, x1] x [y0, y1] (the separating-axis
    test: the square's axes and the normals of the shape's edges)."""
    if shape[:, 0].max() < x0 or shape[:, 0].min() > x1 or shape[:, 1].max() < y0 or shape[:, 1].min() > y1:
        return True
    n = len(shape)
    for e in range(edges):
        nx, ny = shape[e, 1] - shape[(e + 1) % n, 1], shape[(e + 1) % n, 0] - shape[e, 0]
        lo = hi = shape[0, 0] * nx + shape[0, 1] * ny
        for v in range(1, n):
            d = shape[v, 0] * nx + shape[v, 1] * ny
            lo, hi = min(lo, d), max(hi, d)
        c0, c1, c2, c3 = x0 * nx + y0 * ny, x1 * nx + y0 * ny, x0 * nx + y1 * ny, x1 * nx + y1 * ny
        if max(c0, c1, c2, c3) < lo or min(c0, c1, c2, c3) > hi:
            return True
    return False


@njit(cache=True)
def shape_clearance(shape: np.ndarray, blocked: np.ndarray, res: float, reach: float) -> float:
    """`clearance` compiled, for other kernels: `shape` a float64 (n, 2) array, `blocked` bool."""
    h, w = blocked.shape
    n = len(shape)
    edges = 0 if n == 1 else 1 if n == 2 else n
    cx0 = max(math.floor((shape[:, 0].min() - reach) / res), 0)
    cy0 = max(math.floor((shape[:, 1].min() - reach) / res), 0)
    cx1 = min(math.floor((shape[:, 0].max() + reach) / res), w - 1)
    cy1 = min(math.floor((shape[:, 1].max() + reach) / res), h - 1)
    best = reach
    for y in range(cy0, cy1 + 1):
        for x in range(cx0, cx1 + 1):
            if not blocked[y, x]:
                continue
            x0, y0, x1, y1 = x * res, y * res, (x + 1) * res, (y + 1) * res
            if edges and not _separated(shape, edges, x0, y0, x1, y1):
                return 0.0
            for v in range(n):
                dx = max(x0 - shape[v, 0], 0.0, shape[v, 0] - x1)
                dy = max(y0 - shape[v, 1], 0.0, shape[v, 1] - y1)
                best = min(best, math.hypot(dx, dy))
            for e in range(edges):
                a, b = shape[e], shape[(e + 1) % n]
                for px, py in ((x0, y0), (x1, y0), (x0, y1), (x1, y1)):
                    best = min(best, _segment_distance(px, py, a[0], a[1], b[0], b[1]))
    return best


def clearance(shape: np.ndarray, blocked: np.ndarray, res: float, reach: float) -> float:
    """Distance from a convex `shape` (vertices in order, metres) to the nearest blocked cell's square;
    `reach` bounds the search (an obstacle further off counts as `reach`)."""
    return float(shape_clearance(np.ascontiguousarray(shape, dtype=np.float64).reshape(-1, 2),
                                   np.asarray(blocked, dtype=np.bool_), float(res), float(reach)))


def edge_clearance(points: np.ndarray, shape: tuple[int, ...], res: float) -> np.ndarray:
    """Distance (m) from each of `points` (east, north) to the edge of a map of `shape` (rows, columns) cells of
    `res` m, 0 off it: the edge is an obstacle as planning's inflation has it (grid.inflate).

    Example:
        >>> edge_clearance(np.array([[0.5, 3.0], [2.0, 2.0], [-1.0, 1.0]]), (5, 4), 1.0).tolist()
        [0.5, 2.0, 0.0]
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    h, w = shape[:2]
    return np.maximum(np.minimum.reduce([p[:, 0], p[:, 1], w * res - p[:, 0], h * res - p[:, 1]]), 0.0)

