"""The grid neighbourhood: which moves a rover may make from a cell.

Headings are indexed clockwise from north, so heading index k points at compass
bearing ``k * 360 / K`` (K = 4 or 8). A move in heading k changes the cell by
``(dx[k], dy[k])`` (x east, y north) and has length ``step[k]`` cells.

Example:
    >>> n = neighbourhood(4)
    >>> n.compass.tolist(), n.dx.tolist(), n.dy.tolist()
    ([0.0, 90.0, 180.0, 270.0], [0, 1, 0, -1], [1, 0, -1, 0])
    >>> float(n.turn_deg[0, 2])   # north to south is a U-turn
    180.0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Neighbourhood:
    """Move vectors, lengths and pairwise heading changes of a 4- or 8-connected grid."""

    connectivity: int
    dx: np.ndarray  # int64[K]
    dy: np.ndarray  # int64[K]
    step: np.ndarray  # float64[K], cells
    compass: np.ndarray  # float64[K], degrees clockwise from north
    turn_deg: np.ndarray  # float64[K, K], smallest heading change between two moves


def angle_between(a_deg: float | np.ndarray, b_deg: float | np.ndarray) -> np.ndarray:
    """Smallest absolute difference between two compass headings, in [0, 180] degrees."""
    d = np.abs((np.asarray(a_deg, dtype=float) - np.asarray(b_deg, dtype=float)) % 360.0)
    return np.minimum(d, 360.0 - d)


def neighbourhood(connectivity: int) -> Neighbourhood:
    """The 4- (paper) or 8-connected move set, headings clockwise from north."""
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, not {connectivity}")
    compass = np.arange(connectivity) * (360.0 / connectivity)
    rad = np.radians(compass)
    dx = np.rint(np.sin(rad)).astype(np.int64)
    dy = np.rint(np.cos(rad)).astype(np.int64)
    step = np.hypot(dx, dy).astype(np.float64)
    turn = angle_between(compass[:, None], compass[None, :])
    return Neighbourhood(connectivity, dx, dy, step, compass, turn)


def compass_of_move(dx: int, dy: int) -> float:
    """Compass bearing (0 = north, 90 = east) of a move by (dx, dy) cells."""
    return float(np.degrees(np.arctan2(dx, dy)) % 360.0)
