"""The route as the vehicle drives it, and waypoints chosen so that what it drives stays clear.

ArduPilot Rover (and the bundled stub) counts a waypoint reached inside WP_RADIUS. Before a turn
sharper than WP_PIVOT_ANGLE it stops at the waypoint and pivots; at a gentler turn it leaves for
the next leg as soon as it is within WP_RADIUS, cutting the corner inside the triangle of where it
turned off, the waypoint and where it is back on the next leg (and a little outside it:
CORNER_SLACK). A waypoint within WP_RADIUS of where the rover stands is passed over at once, and
the rover heads for the next one from where it is. So the route's cells all clearing the
obstacles is not enough: a one-cell jog shorter than WP_RADIUS beside a pillar is skipped, and
the rover cuts from the jog's start to the next turn past the pillar.

A pivot does not happen exactly on the waypoint: the rover comes to rest a little past it
(ArduPilot Rover SITL, skid-steer: 0.2-0.5 m, more the faster it came), turns there, and carries
that offset sideways onto the next leg, back on its line only several metres on (its position
controller is slow to correct it). So at a pivot the model sweeps the overshoot and the road ahead
offset by it for PIVOT_CARRY_M, across a gentler waypoint too; and the last leg past its end.

`drivable_marks` walks the turning points with that model. Where a leg is too short to be driven
or what the rover sweeps on it comes within its radius of an obstacle, it chooses other cells of
the same route as waypoints near the fault: the least intrusion, then the fewest waypoints, then
the shortest drive, by a small dynamic programme over those cells (every leg longer than
WP_RADIUS). The cells of the route, and so its length and the searched optimum, are unchanged;
only which of them are uploaded differs. Where no choice drives clear, the planner closes that
stretch and searches again (planner.REROUTES).

Example (1 m cells, WP_RADIUS 1.5 m: the one-cell jog at x 2 -> 3 cannot be driven):
    >>> import numpy as np
    >>> cells = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [3, 1], [4, 1], [5, 1], [6, 1]])
    >>> blocked = np.zeros((4, 8), dtype=bool)
    >>> model = DriveModel(radius_m=0.3, wp_radius_m=1.5, pivot_angle_deg=60.0, rejoin_m=3.0)
    >>> fix = drivable_marks(cells, np.array([0, 2, 3, 7]), np.array([7]), blocked, 1.0, model)
    >>> fix.marks.tolist(), fix.repaired, fix.faults, fix.intrusion_m
    ([0, 3, 7], 1, 0, 0.0)

Example (east along a wall, a pivot at (3, 0) and north past a block at (4, 2)):
    >>> cells = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [3, 1], [3, 2], [3, 3], [3, 4]])
    >>> blocked = np.zeros((5, 6), dtype=bool)
    >>> blocked[1:, :3] = blocked[2, 4] = True
    >>> exact = DriveModel(radius_m=0.3, wp_radius_m=0.5, pivot_angle_deg=60.0, rejoin_m=1.0)
    >>> drivable_marks(cells, np.array([0, 3, 7]), np.array([7]), blocked, 1.0, exact).faults
    0
    >>> lagging = DriveModel(radius_m=0.3, wp_radius_m=0.5, pivot_angle_deg=60.0, rejoin_m=1.0, overshoot_m=0.4)
    >>> fix = drivable_marks(cells, np.array([0, 3, 7]), np.array([7]), blocked, 1.0, lagging)
    >>> fix.faults, round(float(fix.intrusion_m), 2)  # it rests 0.4 m east of (3, 0), passes the block 0.1 m off
    (1, 0.2)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from rover_planner.planning.clearance import shape_clearance
from rover_planner.planning.search_core import is_cached
from rover_planner.planning.settings import VehicleSettings

_EPS = 1e-9
# A corner cut is a curve, not the triangle: steering for a lookahead point on the next leg, the
# rover overshoots it. Driven in the bundled simulator at 1.5 m/s (lookahead 0.75 m), it strayed up
# to 0.009 / 0.028 / 0.05 / 0.086 / 0.151 m outside the triangle at 5 / 15 / 27 / 45 / 59 degrees;
# a quarter of the lookahead times the sine of the turn bounds all of these.
CORNER_SLACK = 0.25
# How far along the road after a pivot ArduPilot Rover SITL (skid-steer, defaults) still ran offset by the
# overshoot: 0.2-0.3 m of a 0.3-0.46 m overshoot was left 8 m on after right-angle pivots in the warehouse.
PIVOT_CARRY_M = 8.0
WINDOW_CELLS = 6  # route cells either side of a turning point that may stand in for it
# (waypoints back, turning points ahead) re-chosen around a fault, tried in turn until one drives clear
WIDENINGS = ((0, 1), (1, 1), (0, 2), (1, 2), (2, 2), (2, 3), (3, 3))


@dataclass(frozen=True)
class DriveModel:
    """What the planner assumes of the vehicle's waypoint following: its radius, WP_RADIUS, WP_PIVOT_ANGLE,
    how far past a corner it cuts it is back on the next leg (`rejoin_m`), and how far past a waypoint
    it comes to rest where it stops (`overshoot_m`, carried onto the road ahead after a pivot)."""

    radius_m: float
    wp_radius_m: float
    pivot_angle_deg: float
    rejoin_m: float
    overshoot_m: float = 0.0

    @classmethod
    def of(cls, vehicle: VehicleSettings, resolution: float) -> DriveModel:
        """The mission's vehicle. WP_RADIUS defaults to half a cell, as the bundled simulator's does; the
        rejoin distance is the simulator's line-tracking lookahead (2 WP_RADIUS, or 0.5 s at WP_SPEED). An
        Ackermann vehicle cannot pivot: it drives through every corner (pivot angle 180)."""
        wp_radius = vehicle.acceptance_radius_m(resolution)
        pivot = 180.0 if vehicle.steering == "ackermann" else vehicle.pivot_angle_deg
        return cls(vehicle.radius_m, wp_radius, pivot, max(2 * wp_radius, 0.5 * vehicle.speed_m_s),
                   vehicle.stop_overshoot_m())


@dataclass(frozen=True)
class DrivableMarks:
    """Waypoint indices into the route (the first is where the rover starts, not uploaded); how many
    times waypoints were re-chosen around a fault (`repaired`); the faults left, legs still within the
    rover's radius of an obstacle or, with nothing near drivable, to a waypoint the vehicle will pass
    over (`faulty`); and how deep the worst goes."""

    marks: np.ndarray
    repaired: int
    faulty: list[tuple[int, int]]  # legs left not clear, as (from, to) route indices
    intrusion_m: float  # the deepest one comes inside the radius (inf: a waypoint passed over)

    @property
    def faults(self) -> int:
        return len(self.faulty)

    def figures(self) -> dict[str, float | int | None]:
        """For logs and JSON: legs_mended, legs_not_clear and intrusion_m (None: a waypoint passed over)."""
        return {"legs_mended": self.repaired, "legs_not_clear": self.faults,
                "intrusion_m": None if math.isinf(self.intrusion_m) else self.intrusion_m}

    def warning(self) -> str:
        """The faults left, in words ('' if none)."""
        if not self.faults:
            return ""
        depth = "one to a waypoint it passes over" if math.isinf(self.intrusion_m) else \
            f"{self.intrusion_m * 100:.0f} cm inside the radius at worst"
        return (f"{self.faults} leg(s) come within vehicle.radius_m of an obstacle as the vehicle drives them "
                f"({depth})")


@njit(cache=True)
def _unit(points: np.ndarray, a: int, b: int) -> tuple[float, float, float]:
    """The unit vector from node `a` to node `b` (zero where they coincide), and the distance."""
    dx, dy = points[b, 0] - points[a, 0], points[b, 1] - points[a, 1]
    d = math.hypot(dx, dy)
    return (dx / d, dy / d, d) if d > _EPS else (0.0, 0.0, 0.0)


@njit(cache=True)
def _turn_deg(ix: float, iy: float, ox: float, oy: float) -> float:
    return math.degrees(math.atan2(abs(ix * oy - iy * ox), ix * ox + iy * oy))


@njit(cache=True)
def _intrusion(points: np.ndarray, earlier: int, before: int, at: int, to: int, blocked: np.ndarray, res: float,
               radius: float, wp_radius: float, pivot_deg: float, rejoin_m: float, overshoot_m: float,
               through: bool) -> float:
    """How far (metres) what the rover sweeps from node `at` to node `to`, having come from `before`
    (-1: it starts at `at`, stopped) and before that from `earlier`, comes inside its radius of an
    obstacle: the leg (past its end by `overshoot_m` if it is the last); the corner it cuts at `at`
    with CORNER_SLACK; after a pivot at `at`, or at `before` within PIVOT_CARRY_M, the overshoot and
    the leg offset by it. Infinite when `to` is too near to be driven to (unless it is the last node:
    the route's end, reached already), or when the rover goes straight on at `at` and not `through`
    (in this model such a waypoint would only cut the carry short; the rover drives on as if it
    were not there)."""
    last = to == len(points) - 1
    ox, oy, out_len = _unit(points, at, to)
    if out_len <= wp_radius:
        return 0.0 if last else math.inf
    px, py = points[at, 0], points[at, 1]
    past = overshoot_m if last else 0.0
    ex, ey = points[to, 0] + ox * past, points[to, 1] + oy * past
    ix, iy, back_len, turn = ox, oy, 0.0, 0.0
    if before >= 0:
        ix, iy, back_len = _unit(points, before, at)
        turn = _turn_deg(ix, iy, ox, oy)
        if turn < 1e-6 and not through:
            return math.inf
    # The offset the rover carries onto this leg, and how far: from a pivot here, or from one at `before`.
    sx, sy, carry = 0.0, 0.0, 0.0
    if overshoot_m > 0.0 and turn > pivot_deg:
        sx, sy, carry = ix * overshoot_m, iy * overshoot_m, min(PIVOT_CARRY_M, out_len)
    elif overshoot_m > 0.0 and earlier >= 0 and back_len < PIVOT_CARRY_M:
        jx, jy, _ = _unit(points, earlier, before)
        if _turn_deg(jx, jy, ix, iy) > pivot_deg:
            sx, sy, carry = jx * overshoot_m, jy * overshoot_m, min(PIVOT_CARRY_M - back_len, out_len)
    if carry > 0.0:  # a trapezoid (a segment after a U-turn)
        shape = np.empty((4, 2))
        shape[0, 0], shape[0, 1], shape[1, 0], shape[1, 1] = px, py, px + sx, py + sy
        shape[2, 0], shape[2, 1] = px + sx + ox * carry, py + sy + oy * carry
        shape[3, 0], shape[3, 1] = ex, ey
    else:
        shape = np.empty((2, 2))
        shape[0, 0], shape[0, 1], shape[1, 0], shape[1, 1] = px, py, ex, ey
    gap = radius - shape_clearance(shape, blocked, res, radius)
    if 1e-6 <= turn <= pivot_deg:  # not a pivot: the corner is cut
        off, on = min(wp_radius, back_len), min(rejoin_m, out_len)
        corner = np.empty((3, 2))
        corner[0, 0], corner[0, 1] = px - ix * off, py - iy * off
        corner[1, 0], corner[1, 1] = px, py
        corner[2, 0], corner[2, 1] = px + ox * on, py + oy * on
        need = radius + CORNER_SLACK * rejoin_m * math.sin(math.radians(turn))
        gap = max(gap, need - shape_clearance(corner, blocked, res, need))
    return gap if gap > _EPS else 0.0


@njit(cache=True)
def _intrusions(points: np.ndarray, nodes: np.ndarray, blocked: np.ndarray, res: float, radius: float,
                wp_radius: float, pivot_deg: float, rejoin_m: float, overshoot_m: float) -> np.ndarray:
    """_intrusion of every leg nodes[i - 1] -> nodes[i] in turn (having come from nodes[i - 2]), in one call."""
    out = np.zeros(len(nodes))
    for i in range(1, len(nodes)):
        before = nodes[i - 2] if i > 1 else -1
        earlier = nodes[i - 3] if i > 2 else -1
        out[i] = _intrusion(points, earlier, before, nodes[i - 1], nodes[i], blocked, res, radius, wp_radius,
                            pivot_deg, rejoin_m, overshoot_m, True)
    return out


@njit(cache=True)
def _choose(points: np.ndarray, nodes: np.ndarray, mandatory: np.ndarray, earlier: int, before: int,
            blocked: np.ndarray, res: float, radius: float, wp_radius: float, pivot_deg: float, rejoin_m: float,
            overshoot_m: float) -> tuple[np.ndarray, float]:
    """From nodes[0] to nodes[-1] through some of `nodes` (increasing), having come from `before` and
    `earlier`: the least intrusion (the worst leg's), then the fewest waypoints, then the shortest
    drive; no `mandatory` node passed over, and none but those a waypoint on a straight line.
    Returns, for each node, the index in `nodes` of the one before it (-1: none; -2 for the last:
    not reachable at all) and the worst intrusion."""
    m = len(nodes)
    worst = np.full(m, math.inf)
    count = np.zeros(m, dtype=np.int64)
    length = np.zeros(m)
    came = np.full(m, -2, dtype=np.int64)
    worst[0], came[0] = 0.0, -1
    for k in range(1, m):
        j = nodes[k]
        for t in range(k - 1, -1, -1):
            if came[t] != -2:
                i = nodes[t]
                b = before if t == 0 else nodes[came[t]]
                e = earlier if t == 0 else before if came[t] == 0 else nodes[came[came[t]]]
                w = max(worst[t], _intrusion(points, e, b, i, j, blocked, res, radius, wp_radius, pivot_deg, rejoin_m,
                                             overshoot_m, mandatory[t] or t == 0))
                if w < math.inf:
                    c = count[t] + 1
                    d = length[t] + math.hypot(points[j, 0] - points[i, 0], points[j, 1] - points[i, 1])
                    if came[k] == -2 or w < worst[k] or (w == worst[k] and (c < count[k] or (
                            c == count[k] and d < length[k]))):
                        worst[k], count[k], length[k], came[k] = w, c, d, t
            if mandatory[t] and t != 0:
                break  # no leg may pass over a goal
    return came, worst[m - 1]


def mending_is_compiled() -> bool:
    """Whether the waypoint-mending kernels are in numba's on-disk cache."""
    return is_cached(_choose) and is_cached(_intrusion) and is_cached(_intrusions)


class _Walk:
    """Node 0 is where the rover stands; node i + 1 is the centre of route cell i."""

    def __init__(self, points: np.ndarray, mandatory: set[int], blocked: np.ndarray, res: float,
                 model: DriveModel) -> None:
        self.points, self.mandatory = points, mandatory
        self.blocked = np.ascontiguousarray(blocked, dtype=np.bool_)
        self.params = (res, model.radius_m, model.wp_radius_m, model.pivot_angle_deg, model.rejoin_m,
                       model.overshoot_m)

    def intrusion(self, out: list[int], to: int) -> float:
        """How far what the rover sweeps from the last node of `out` to node `to` comes inside its radius (see
        _intrusion)."""
        return float(_intrusion(self.points, *_behind(out, len(out) - 1), out[-1], to, self.blocked, *self.params,
                                True))

    def intrusions(self, nodes: list[int]) -> np.ndarray:
        """intrusion() of each leg along `nodes` (0 for the first node)."""
        return _intrusions(self.points, np.array(nodes, dtype=np.int64), self.blocked, *self.params)

    def choose(self, out: list[int], lo_at: int, hi: int, near: list[int]) -> tuple[list[int], float] | None:
        """Waypoints from node out[lo_at] to node `hi` among `near` (see _choose); None when none can be driven."""
        lo = out[lo_at]
        nodes = np.array(sorted({lo, hi} | {n for n in near if lo < n < hi} | {n for n in self.mandatory
                                                                                 if lo < n < hi}), dtype=np.int64)
        mandatory = np.array([n in self.mandatory for n in nodes.tolist()], dtype=np.bool_)
        came, worst = _choose(self.points, nodes, mandatory, *_behind(out, lo_at), self.blocked, *self.params)
        if came[-1] == -2:
            return None
        path, t = [], len(nodes) - 1
        while t > 0:
            path.append(int(nodes[t]))
            t = int(came[t])
        return path[::-1], float(worst)


def _behind(out: list[int], i: int) -> tuple[int, int]:
    """The two nodes before out[i] (-1 where there are none), the earlier first."""
    return (out[i - 2] if i > 1 else -1), (out[i - 1] if i > 0 else -1)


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
    depths = walk.intrusions([0, *targets])
    if not depths.any():  # the usual case, checked in one compiled pass: every leg drives clear as it is
        return DrivableMarks(np.array([0, *marks[1:]], dtype=np.int64), 0, [], 0.0)
    out: list[int] = [0]
    repaired = 0
    k = 0
    while k < len(targets):
        if walk.intrusion(out, targets[k]) == 0.0:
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
            chosen = walk.choose(out, lo_at, targets[hi_k], near)
            if chosen is not None and (found is None or chosen[1] < found[0]):
                found = (chosen[1], lo_at, chosen[0], hi_k)
                if chosen[1] == 0.0:
                    break
        if found is None:
            out.append(targets[k])  # nothing near can be driven at all: the vehicle will pass over it
            k += 1
            continue
        _, lo_at, path, hi_k = found
        out = out[: lo_at + 1] + path
        k = hi_k + 1
        repaired += 1
    faulty, worst_m = [], 0.0
    for i, depth in enumerate(walk.intrusions(out)):
        if depth > 0.0:
            faulty.append((max(out[i - 1] - 1, 0), out[i] - 1))
            worst_m = max(worst_m, depth)
    return DrivableMarks(np.array([n - 1 if n else 0 for n in out], dtype=np.int64), repaired, faulty, worst_m)
