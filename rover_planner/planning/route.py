"""What a cell route measures: length, turns, heading change, cost, and its turning points.

Example:
    >>> import numpy as np
    >>> cells = np.array([[0, 0], [0, 1], [1, 1], [2, 1]])
    >>> m = route_metrics(cells, resolution=0.5, turn_cost_m=2.0, start_heading=None)
    >>> m.length_m, m.turns, m.heading_change_deg, m.cost_m
    (1.5, 1, 90.0, 3.5)
    >>> [route_metrics(cells, 0.5, 2.0, start_heading=h).turns for h in (90.0, 0.4)]  # (a reported heading)
    [2, 1]
    >>> turning_point_indices(cells).tolist()
    [0, 1, 3]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rover_planner.planning.moves import angle_between
from rover_planner.planning.turn_cost import PivotModel

HEADING_NOISE_DEG = 1.0  # a start heading this close to the first move's is not counted as a turn


@dataclass(frozen=True)
class RouteMetrics:
    """Length in metres, number of heading changes, their sum in degrees, and the route's cost."""

    length_m: float
    turns: int
    heading_change_deg: float
    cost_m: float


def _moves(cells: np.ndarray) -> np.ndarray:
    return np.diff(np.asarray(cells, dtype=np.int64).reshape(-1, 2), axis=0)


def move_bearings(cells: np.ndarray) -> np.ndarray:
    """Compass bearing (degrees, 0 = north) of each move along the route."""
    d = _moves(cells)
    return np.degrees(np.arctan2(d[:, 0], d[:, 1])) % 360.0


def route_metrics(
    cells: np.ndarray, resolution: float, turn_cost_m: float, start_heading: float | None,
    model: PivotModel | None = None,
) -> RouteMetrics:
    """Measure a route of neighbouring cells; a turn from `start_heading` counts when given. Its cost is
    length + turn_cost_m per 90 degrees (the paper's), or with `model` length + the time its heading
    changes lose driven at cruise speed (the travel-time cost), in metres."""
    d = _moves(cells)
    length = float(np.hypot(d[:, 0], d[:, 1]).sum()) * resolution
    bearings = move_bearings(cells)
    if start_heading is not None and len(bearings):
        bearings = np.concatenate([[start_heading], bearings])
    changes = angle_between(bearings[:-1], bearings[1:]) if len(bearings) > 1 else np.zeros(0)
    turned = changes > 1e-9
    if start_heading is not None and len(turned):
        turned[0] = changes[0] > HEADING_NOISE_DEG  # a vehicle's reported heading is never exactly a move's
    change = float(changes.sum())
    if model is None:
        return RouteMetrics(length, int(turned.sum()), change, length + turn_cost_m * change / 90.0)
    lost = model.lost_s(changes)
    if start_heading is not None and len(changes):
        lost[0] = model.start_s(changes[0])
    return RouteMetrics(length, int(turned.sum()), change, length + model.speed_m_s * float(lost.sum()))


def turning_point_indices(cells: np.ndarray) -> np.ndarray:
    """Indices into `cells` of the start, every cell where the direction changes, and the goal."""
    n = len(np.asarray(cells).reshape(-1, 2))
    if n <= 2:
        return np.arange(n)
    d = _moves(cells)
    corners = np.nonzero(np.any(d[1:] != d[:-1], axis=1))[0] + 1
    return np.concatenate([[0], corners, [n - 1]])
