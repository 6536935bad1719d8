"""The route as the vehicle drives it, and waypoints chosen so that what it drives stays clear.

ArduPilot Rover (and the bundled stub) counts a waypoint reached inside WP_RADIUS. Before a turn
sharper than WP_PIVOT_ANGLE it stops at the waypoint and pivots; at a gentler turn it leaves for
the next leg as soon as it is within WP_RADIUS, cutting the corner inside the triangle of where it
turned off, the waypoint and where it is back on the next leg. A waypoint within WP_RADIUS of where the rover stands
is passed over at once, and the rover heads for the next one from where it is. So the route's
cells all clearing the obstacles is not enough: a one-cell jog shorter than WP_RADIUS beside a
pillar is skipped, and the rover cuts from the jog's start to the next turn past the pillar.

`drivable_marks` walks the turning points with that model. Where a leg is too short to be driven
or what the rover sweeps on it comes within its radius of an obstacle, it chooses other cells of
the same route as waypoints near the fault: the fewest waypoints, then the shortest drive, by a
small dynamic programme over those cells, with every leg longer than WP_RADIUS and clear. The
cells of the route, and so its length and the searched optimum, are unchanged; only which of
them are uploaded differs.

Example (1 m cells, WP_RADIUS 1.5 m: the one-cell jog at x 2 -> 3 cannot be driven):
    >>> import numpy as np
    >>> cells = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [3, 1], [4, 1], [5, 1], [6, 1]])
    >>> blocked = np.zeros((4, 8), dtype=bool)
    >>> model = DriveModel(radius_m=0.3, wp_radius_m=1.5, pivot_angle_deg=60.0, rejoin_m=3.0)
    >>> fix = drivable_marks(cells, np.array([0, 2, 3, 7]), np.array([7]), blocked, 1.0, model)
    >>> fix.marks.tolist(), fix.repaired, fix.faults, fix.intrusion_m
    ([0, 3, 7], 1, 0, 0.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rover_planner.clearance import clearance
from rover_planner.mission import VehicleSettings

_EPS = 1e-9
WINDOW_CELLS = 6  # route cells either side of a turning point that may stand in for it
# (waypoints back, turning points ahead) re-chosen around a fault, tried in turn until one drives clear
WIDENINGS = ((0, 1), (1, 1), (0, 2), (1, 2), (2, 2), (2, 3), (3, 3))


@dataclass(frozen=True)
class DriveModel:
    """What the planner assumes of the vehicle's waypoint following: its radius, WP_RADIUS, WP_PIVOT_ANGLE,
    and how far past a corner it cuts it is back on the next leg (`rejoin_m`)."""

    radius_m: float
    wp_radius_m: float
    pivot_angle_deg: float
    rejoin_m: float

    @classmethod
    def of(cls, vehicle: VehicleSettings, resolution: float) -> DriveModel:
        """The mission's vehicle. WP_RADIUS defaults to half a cell, as the bundled simulator's does; the
        rejoin distance is the simulator's line-tracking lookahead (2 WP_RADIUS, or 0.5 s at WP_SPEED)."""
        wp_radius = acceptance_radius_m(vehicle, resolution)
        return cls(vehicle.radius_m, wp_radius, vehicle.pivot_angle_deg, max(2 * wp_radius, 0.5 * vehicle.speed_m_s))


def acceptance_radius_m(vehicle: VehicleSettings, resolution: float) -> float:
    """The vehicle's WP_RADIUS: the mission's `vehicle.wp_radius_m`, or half a cell."""
    return vehicle.wp_radius_m if vehicle.wp_radius_m is not None else resolution / 2


@dataclass(frozen=True)
class DrivableMarks:
    """Waypoint indices into the route (the first is where the rover starts, not uploaded), how many
    faults were mended by choosing other cells, and how many legs still come within the rover's radius
    of an obstacle (or, with nothing near drivable, keep a waypoint the vehicle will pass over), and
    how deep."""

    marks: np.ndarray
    repaired: int
    faults: int
    intrusion_m: float  # the deepest a leg left not clear comes inside the radius (inf: a leg passed over)


class _Walk:
    """Node 0 is where the rover stands; node i + 1 is the centre of route cell i."""

    def __init__(self, points: np.ndarray, mandatory: set[int], blocked: np.ndarray, res: float,
                 model: DriveModel) -> None:
        self.points, self.mandatory, self.blocked, self.res, self.model = points, mandatory, blocked, res, model

    def swept(self, before: int | None, at: int, to: int) -> list[np.ndarray] | None:
        """What the rover sweeps from node `at` to node `to` having come from `before` (None: it starts
        at `at`, stopped): the leg, and the corner it cuts at `at`; None when `to` is too near to be
        driven to."""
        p, q = self.points[at], self.points[to]
        if math.dist(p, q) <= self.model.wp_radius_m:
            return None
        leg = np.array([p, q])
        if before is None:
            return [leg]
        back, out = p - self.points[before], q - p
        turn = math.degrees(abs(math.atan2(back[0] * out[1] - back[1] * out[0], float(back @ out))))
        if turn > self.model.pivot_angle_deg or turn < 1e-6:
            return [leg]  # stops and pivots at `at` (or drives straight through it)
        turn_off = p - back / np.hypot(*back) * min(self.model.wp_radius_m, float(np.hypot(*back)))
        rejoin = p + out / np.hypot(*out) * min(self.model.rejoin_m, float(np.hypot(*out)))
        return [leg, np.array([turn_off, p, rejoin])]

    def intrusion(self, before: int | None, at: int, to: int) -> float:
        """How far (metres) what the rover sweeps from `at` to `to` comes inside its radius of an obstacle;
        infinite when `to` is too near to be driven to (unless it ends the route: reached already)."""
        shapes = self.swept(before, at, to)
        if shapes is None:
            return 0.0 if to == len(self.points) - 1 else math.inf
        radius = self.model.radius_m
        gap = radius - min(clearance(shape, self.blocked, self.res, radius) for shape in shapes)
        return gap if gap > _EPS else 0.0

    def choose(self, before: int | None, lo: int, hi: int, near: list[int]) -> tuple[list[int], float] | None:
        """From node `lo` to node `hi` among `near`: the least intrusion (the worst leg's), then the fewest
        waypoints, then the shortest drive; no mandatory node passed over. None when no leg sequence
        can be driven at all."""
        nodes = sorted({n for n in near if lo < n < hi} | {n for n in self.mandatory if lo < n < hi} | {hi})
        best: dict[int, tuple[float, int, float]] = {lo: (0.0, 0, 0.0)}
        came: dict[int, int | None] = {lo: before}
        order = [lo, *nodes]
        for k, j in enumerate(order[1:], start=1):
            for i in reversed(order[:k]):
                if i in best:
                    worst = max(best[i][0], self.intrusion(came[i], i, j))
                    if worst < math.inf:
                        cost = (worst, best[i][1] + 1, best[i][2] + math.dist(self.points[i], self.points[j]))
                        if j not in best or cost < best[j]:
                            best[j], came[j] = cost, i
                if i in self.mandatory and i != lo:
                    break  # no leg may pass over a goal
        if hi not in best:
            return None
        path, n = [], hi
        while n != lo:
            path.append(n)
            n = came[n]  # type: ignore[assignment]
        return path[::-1], best[hi][0]


def drivable_marks(
    cells: np.ndarray,
    marks: np.ndarray,
    goal_at: np.ndarray,
    blocked: np.ndarray,
    res: float,
    model: DriveModel,
    start_m: tuple[float, float] | None = None,
) -> DrivableMarks:
    """Waypoints among `cells` (a route over `blocked`, metres per cell `res`) that the vehicle can drive
    clear of obstacles, starting from the turning points `marks`; `goal_at` are route indices that must
    stay waypoints; `start_m` is where the rover stands (default: the first cell's centre).

    The result's marks start with 0 (the rover's cell, not uploaded); a later 0 sends the rover to its
    cell's centre first.
    """
    centres = (np.asarray(cells, dtype=float).reshape(-1, 2) + 0.5) * res
    here = centres[0] if start_m is None else np.asarray(start_m, dtype=float)
    walk = _Walk(np.vstack([here, centres]), {int(g) + 1 for g in goal_at}, blocked, res, model)
    targets = [int(m) + 1 for m in marks[1:]]
    out: list[int] = [0]
    repaired = faults = 0
    worst_m = 0.0
    k = 0
    while k < len(targets):
        before = out[-2] if len(out) > 1 else None
        if walk.intrusion(before, out[-1], targets[k]) == 0.0:
            out.append(targets[k])
            k += 1
            continue
        # Re-choose the waypoints around the fault, wider and wider until one drives clear; if none
        # does, the least intrusion found (the original waypoint if nothing near can be driven at all).
        found: tuple[float, int, list[int], int] | None = None
        tried = set()
        for back, ahead in WIDENINGS:
            lo_at = max(len(out) - 1 - back, 0)
            hi_k = min(k + ahead - 1, len(targets) - 1)
            if (lo_at, hi_k) in tried or any(n in walk.mandatory for n in out[lo_at + 1 :]):
                continue
            tried.add((lo_at, hi_k))
            around = [out[lo_at], *out[lo_at + 1 :], *targets[k : hi_k + 1]]
            near = [n + d for n in around for d in range(-WINDOW_CELLS, WINDOW_CELLS + 1) if n + d >= 1]
            chosen = walk.choose(out[lo_at - 1] if lo_at > 0 else None, out[lo_at], targets[hi_k], near)
            if chosen is not None and (found is None or chosen[1] < found[0]):
                found = (chosen[1], lo_at, chosen[0], hi_k)
                if chosen[1] == 0.0:
                    break
        if found is None:
            out.append(targets[k])
            k += 1
            faults += 1
            worst_m = math.inf
            continue
        worst, lo_at, path, hi_k = found
        out = out[: lo_at + 1] + path
        k = hi_k + 1
        repaired += 1
        faults += worst > 0.0
        worst_m = max(worst_m, worst)
    return DrivableMarks(np.array([n - 1 if n else 0 for n in out], dtype=np.int64), repaired, faults, worst_m)
