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

import numpy as np

UNKNOWN = 65535
_INSIDE_M = 0.01  # a reading is the obstacle's surface: look 1 cm beyond it, into the obstacle


def obstacle_points(x: float, y: float, heading: float, distances_cm: np.ndarray, increment_deg: float,
                    angle_offset_deg: float, min_cm: int, max_cm: int, body_frame: bool) -> np.ndarray:
    """(N, 2) points, metres east/north of the map corner, of the obstacles a report saw."""
    d = np.asarray(distances_cm, dtype=float)
    angles = angle_offset_deg + np.arange(len(d)) * increment_deg + (heading if body_frame else 0.0)
    real = (d != UNKNOWN) & (d <= max_cm) & (d >= min_cm)
    r = d[real] / 100.0 + _INSIDE_M
    a = np.radians(angles[real])
    return np.stack([x + r * np.sin(a), y + r * np.cos(a)], axis=1)


def off_known(points: np.ndarray, blocked: np.ndarray, resolution: float, tolerance_m: float) -> np.ndarray:
    """Which `points` are farther than `tolerance_m` from every blocked cell around them: a reading
    within the error of the range (whole cm) and of the pose (1e-7 deg, extrapolated between
    reports) of a known obstacle is that obstacle, not a new one in the free cell beside it.

    >>> b = np.zeros((4, 4), bool); b[1, 2] = True
    >>> off_known(np.array([[1.98, 1.5], [1.5, 1.5]]), b, 1.0, 0.05).tolist()
    [False, True]
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    h, w = blocked.shape
    cx = np.floor(pts[:, 0] / resolution).astype(np.int64)
    cy = np.floor(pts[:, 1] / resolution).astype(np.int64)
    near = np.zeros(len(pts), dtype=bool)
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            x, y = cx + dx, cy + dy
            ok = (x >= 0) & (y >= 0) & (x < w) & (y < h)
            hit = np.zeros(len(pts), dtype=bool)
            hit[ok] = blocked[y[ok], x[ok]]
            ex = np.maximum(np.maximum(x * resolution - pts[:, 0], pts[:, 0] - (x + 1) * resolution), 0.0)
            ey = np.maximum(np.maximum(y * resolution - pts[:, 1], pts[:, 1] - (y + 1) * resolution), 0.0)
            near |= hit & (np.hypot(ex, ey) <= tolerance_m)
    return ~near


def cells_hit(points: np.ndarray, resolution: float, shape: tuple[int, int]) -> np.ndarray:
    """The distinct (x, y) cells of a (height, width) map that `points` fall in."""
    h, w = shape
    cells = np.floor(np.asarray(points).reshape(-1, 2) / resolution).astype(np.int64)
    inside = (cells[:, 0] >= 0) & (cells[:, 1] >= 0) & (cells[:, 0] < w) & (cells[:, 1] < h)
    return np.unique(cells[inside], axis=0)
