"""Fusing lidar reports into the planner's occupancy grid (pure functions on numpy arrays).

An OBSTACLE_DISTANCE message gives, per sector, the distance (cm) to the nearest
obstacle at angle `angle_offset + i * increment` clockwise from the rover's nose
(MAV_FRAME_BODY_FRD) or from north (MAV_FRAME_GLOBAL / LOCAL_NED); `max_distance + 1`
means nothing in range and UINT16_MAX no reading. Each real reading is a point just
beyond the measured range (inside the obstacle's cell), whose cell becomes blocked.

Example:
    >>> pts = obstacle_points(5.0, 5.0, 90.0, np.array([200, 901, 65535]), 5.0, 0.0, 10, 900, body_frame=True)
    >>> np.round(pts, 2).tolist()      # only the first sector saw something: 2 m east
    [[7.01, 5.0]]
    >>> cells_hit(pts, 0.5, (20, 20)).tolist()
    [[14, 10]]
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

UNKNOWN = 65535
_INSIDE_M = 0.01  # a reading is the obstacle's surface: look 1 cm beyond it, into the obstacle


def obstacle_points(x: float, y: float, heading: float, distances_cm: np.ndarray, increment_deg: float,
                    angle_offset_deg: float, min_cm: int, max_cm: int, body_frame: bool) -> np.ndarray:
    """(N, 2) points, metres east/north of the map corner, of the obstacles a report saw."""
    return _obstacle_points(float(x), float(y), float(heading) if body_frame else 0.0,
                            np.asarray(distances_cm, dtype=np.float64), float(increment_deg), float(angle_offset_deg),
                            float(min_cm), float(max_cm))


# Compiled, as are the two below: each runs on every lidar report (10 Hz), and over numpy arrays of a
# few dozen sectors their dozens of small operations cost most of the planner's time per report.
@njit(cache=True)
def _obstacle_points(x: float, y: float, heading: float, d: np.ndarray, increment_deg: float,
                     angle_offset_deg: float, min_cm: float, max_cm: float) -> np.ndarray:
    out = np.empty((len(d), 2))
    n = 0
    for i in range(len(d)):
        if d[i] != UNKNOWN and min_cm <= d[i] <= max_cm:
            r = d[i] / 100.0 + _INSIDE_M
            a = math.radians(angle_offset_deg + i * increment_deg + heading)
            out[n, 0], out[n, 1] = x + r * math.sin(a), y + r * math.cos(a)
            n += 1
    return out[:n].copy()


def off_known(points: np.ndarray, blocked: np.ndarray, resolution: float, tolerance_m: float) -> np.ndarray:
    """Which `points` are farther than `tolerance_m` from every blocked cell around them: a reading
    within the error of the range (whole cm) and of the pose (1e-7 deg, extrapolated between
    reports) of a known obstacle is that obstacle, not a new one in the free cell beside it.

    >>> b = np.zeros((4, 4), bool); b[1, 2] = True
    >>> off_known(np.array([[1.98, 1.5], [1.5, 1.5]]), b, 1.0, 0.05).tolist()
    [False, True]
    """
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    return _off_known(pts, np.asarray(blocked, dtype=np.bool_), float(resolution), float(tolerance_m))


@njit(cache=True)
def _off_known(pts: np.ndarray, blocked: np.ndarray, resolution: float, tolerance_m: float) -> np.ndarray:
    h, w = blocked.shape
    out = np.ones(len(pts), dtype=np.bool_)
    for i in range(len(pts)):
        px, py = pts[i, 0], pts[i, 1]
        cx, cy = math.floor(px / resolution), math.floor(py / resolution)
        for x in range(cx - 1, cx + 2):
            for y in range(cy - 1, cy + 2):
                if 0 <= x < w and 0 <= y < h and blocked[y, x]:
                    # distance from the point to the cell's square
                    ex = max(max(x * resolution - px, px - (x + 1) * resolution), 0.0)
                    ey = max(max(y * resolution - py, py - (y + 1) * resolution), 0.0)
                    if math.hypot(ex, ey) <= tolerance_m:
                        out[i] = False
    return out


def across_edges(points: np.ndarray, origin: tuple[float, float], resolution: float, snap_m: float) -> np.ndarray:
    """`points` read by rays from `origin`, each within `snap_m` of a cell edge moved just across it in the
    ray's direction: the obstacle whose face the ray met lies beyond the edge, not in the cell the ray was
    crossing. Without it a ray grazing a face (a wall it runs nearly along) puts its reading, a centimetre of
    range or pose error short, in the free cell below the face, and that false obstacle can close a passage.
    A reading within `snap_m` of two edges (a corner: either face may be the one met) is left out; other
    readings of the same obstacle place it.

    >>> across_edges(np.array([[4.5, 0.995], [4.5, 0.7], [2.01, 2.99]]), (0.5, 0.5), 1.0, 0.05).round(3).tolist()
    [[4.5, 1.0], [4.5, 0.7]]
    """
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    return _across_edges(pts, float(origin[0]), float(origin[1]), float(resolution), float(snap_m))


@njit(cache=True)
def _across_edges(pts: np.ndarray, ox: float, oy: float, resolution: float, snap_m: float) -> np.ndarray:
    out = np.empty_like(pts)
    nudge = 1e-6 * resolution  # onto the far side of the edge, not on it
    n = 0
    for i in range(len(pts)):
        x, y = pts[i, 0], pts[i, 1]
        ex, ey = round(x / resolution) * resolution, round(y / resolution) * resolution
        near_x, near_y = abs(x - ex) <= snap_m, abs(y - ey) <= snap_m
        if near_x and near_y:
            continue
        if near_x and x != ox:
            x = ex + nudge if x > ox else ex - nudge
        if near_y and y != oy:
            y = ey + nudge if y > oy else ey - nudge
        out[n, 0], out[n, 1] = x, y
        n += 1
    return out[:n].copy()


def cells_hit(points: np.ndarray, resolution: float, shape: tuple[int, int]) -> np.ndarray:
    """The distinct (x, y) cells of a (height, width) map that `points` fall in, in order of x, then y."""
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    return _cells_hit(pts, float(resolution), int(shape[0]), int(shape[1]))


@njit(cache=True)
def _cells_hit(pts: np.ndarray, resolution: float, h: int, w: int) -> np.ndarray:
    keys = np.empty(len(pts), dtype=np.int64)  # one a cell, ordered as (x, y) rows are
    n = 0
    for i in range(len(pts)):
        cx, cy = math.floor(pts[i, 0] / resolution), math.floor(pts[i, 1] / resolution)
        if 0 <= cx < w and 0 <= cy < h:
            keys[n] = cx * h + cy
            n += 1
    keys = np.unique(keys[:n])
    out = np.empty((len(keys), 2), dtype=np.int64)
    for i in range(len(keys)):
        out[i, 0], out[i, 1] = keys[i] // h, keys[i] % h
    return out
