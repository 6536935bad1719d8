"""Obstacle shapes rasterised onto a grid: every cell a shape touches is blocked.

Shapes are given in cell coordinates, where cell (x, y) is the unit square
centred on (x, y). "Touches" includes a shared edge or corner, so a `segment`
is a supercover line: a diagonal wall leaves no gap for a route to slip through.

Example:
    >>> m = segment_mask((4, 4), (0, 0), (3, 3))
    >>> m.astype(int)[::-1]   # north up
    array([[0, 0, 1, 1],
           [0, 1, 1, 1],
           [1, 1, 1, 0],
           [1, 1, 0, 0]])
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

Point = tuple[float, float]
_EPS = 1e-9


def _window(shape: tuple[int, int], x0: float, y0: float, x1: float, y1: float):
    """Cell centres (as broadcastable X, Y) of the cells the box [x0,x1]x[y0,y1] may touch."""
    h, w = shape
    xs = np.arange(max(0, int(np.floor(x0 - 0.5))), min(w, int(np.ceil(x1 + 0.5)) + 1))
    ys = np.arange(max(0, int(np.floor(y0 - 0.5))), min(h, int(np.ceil(y1 + 0.5)) + 1))
    return xs[None, :].astype(float), ys[:, None].astype(float)


def _paste(shape: tuple[int, int], xs: np.ndarray, ys: np.ndarray, hit: np.ndarray) -> np.ndarray:
    mask = np.zeros(shape, dtype=bool)
    if xs.size and ys.size:
        mask[int(ys[0, 0]) : int(ys[-1, 0]) + 1, int(xs[0, 0]) : int(xs[0, -1]) + 1] = hit
    return mask


def _touches_segment(xs: np.ndarray, ys: np.ndarray, p: Point, q: Point) -> np.ndarray:
    """Separating-axis test of each cell square against segment pq (closed sets)."""
    (px, py), (qx, qy) = p, q
    hit = (xs + 0.5 >= min(px, qx) - _EPS) & (xs - 0.5 <= max(px, qx) + _EPS)
    hit = hit & (ys + 0.5 >= min(py, qy) - _EPS) & (ys - 0.5 <= max(py, qy) + _EPS)
    nx, ny = -(qy - py), qx - px
    side = [nx * (xs + cx - px) + ny * (ys + cy - py) for cx in (-0.5, 0.5) for cy in (-0.5, 0.5)]
    lo = np.minimum.reduce(side)
    hi = np.maximum.reduce(side)
    scale = _EPS * max(1.0, abs(nx) + abs(ny))
    return hit & (lo <= scale) & (hi >= -scale)


def segment_mask(shape: tuple[int, int], p: Point, q: Point) -> np.ndarray:
    """Cells touched by the segment from p to q (a supercover line)."""
    xs, ys = _window(shape, min(p[0], q[0]), min(p[1], q[1]), max(p[0], q[0]), max(p[1], q[1]))
    return _paste(shape, xs, ys, _touches_segment(xs, ys, p, q))


def rect_mask(shape: tuple[int, int], a: Point, b: Point) -> np.ndarray:
    """Cells touched by the axis-aligned rectangle with opposite corners a and b."""
    x0, x1 = sorted((a[0], b[0]))
    y0, y1 = sorted((a[1], b[1]))
    xs, ys = _window(shape, x0, y0, x1, y1)
    hit = (xs + 0.5 >= x0 - _EPS) & (xs - 0.5 <= x1 + _EPS) & (ys + 0.5 >= y0 - _EPS) & (ys - 0.5 <= y1 + _EPS)
    return _paste(shape, xs, ys, hit)


def polygon_mask(shape: tuple[int, int], points: Sequence[Point]) -> np.ndarray:
    """Cells touched by the closed polygon through `points` (its inside and its edges)."""
    pts = [(float(x), float(y)) for x, y in points]
    xs, ys = _window(shape, *np.min(pts, axis=0), *np.max(pts, axis=0))
    inside = np.zeros(np.broadcast_shapes(xs.shape, ys.shape), dtype=bool)
    edges = np.zeros_like(inside)
    for (ax, ay), (bx, by) in zip(pts, pts[1:] + pts[:1], strict=True):
        # Even-odd rule on cell centres; edges cover the cells a thin polygon only grazes.
        crosses = (ay > ys) != (by > ys)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = ax + (ys - ay) * (bx - ax) / (by - ay)
        inside ^= crosses & (xs < x_at)
        edges |= _touches_segment(xs, ys, (ax, ay), (bx, by))
    return _paste(shape, xs, ys, inside | edges)


def circle_mask(shape: tuple[int, int], centre: Point, radius: float) -> np.ndarray:
    """Cells touched by the closed disc of `radius` cells around `centre`."""
    cx, cy = centre
    xs, ys = _window(shape, cx - radius, cy - radius, cx + radius, cy + radius)
    gap_x = np.maximum(np.abs(xs - cx) - 0.5, 0.0)
    gap_y = np.maximum(np.abs(ys - cy) - 0.5, 0.0)
    return _paste(shape, xs, ys, np.hypot(gap_x, gap_y) <= radius + _EPS)
