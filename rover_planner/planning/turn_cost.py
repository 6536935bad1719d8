"""What a heading change costs the rover, in the search's unit: cells of driving.

An ArduPilot Rover that pivots (a heading change above WP_PIVOT_ANGLE on a skid-steer
frame) decelerates to a stop, waits WP_PIVOT_DELAY, rotates in place at WP_PIVOT_RATE
and accelerates again. Against driving on at WP_SPEED v with acceleration a, the stop
and restart lose v / a seconds (the ramps cover v^2 / a metres, which cruising covers in
v / a of the 2 v / a they take), and the rotation adds degrees / rate. A change at or
below WP_PIVOT_ANGLE is steered through at cruise speed: the turn-rate limit
(ATC_STR_RAT_MAX) bends the corner into an arc that is shorter than the two legs it
replaces, so it loses no time; it is charged `CORNER_TIE_S` (a millisecond per 45
degrees) only so that among routes equally fast the one with fewer corners wins.
Multiplying lost time by v / resolution turns it into cells.

Two cost models come out of this (`planner.cost`):

- `time` (default): the cost of a route is its travel time; a pivot costs
  v / a + WP_PIVOT_DELAY + degrees / WP_PIVOT_RATE, a driven-through corner next to nothing.
- `paper`: the paper's p(n), linear in the heading change: `turn_cost_m` per 90 degrees
  (auto: the time of one 90-degree pivot, so both models agree on 4-connected grids but for
  U-turns, which `time` charges as one pivot of 180 degrees and `paper` as two turns).

Example:
    >>> auto_turn_cost_m(speed_m_s=2.0, accel_m_s2=1.0, pivot_rate_deg_s=60.0, pivot_delay_s=0.0)
    7.0
    >>> from rover_planner.planning.moves import neighbourhood
    >>> t = TurnCosts.travel_time(neighbourhood(8), PivotModel(2.0, 1.0, 60.0, 60.0, 0.0), resolution=1.0)
    >>> [round(float(c), 3) for c in t.change[0]]   # from north to each heading, in cells
    [0.0, 0.002, 7.0, 8.5, 10.0, 8.5, 7.0, 0.002]
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from itertools import combinations

import numpy as np

from rover_planner.planning.moves import Neighbourhood, angle_between, neighbourhood

COSTS = ("time", "paper")
CORNER_TIE_S = 0.001  # per 45 degrees steered through: breaks ties between equally fast routes
N_CLASSES = 27  # goal-offset classes of the turn lower bound: sign(dx), sign(dy), sign(|dx| - |dy|)


def pivot_time_lost_s(speed_m_s: float, accel_m_s2: float, pivot_rate_deg_s: float, pivot_delay_s: float) -> float:
    """Seconds one 90-degree pivot adds to a route driven at `speed_m_s`."""
    return speed_m_s / accel_m_s2 + pivot_delay_s + 90.0 / pivot_rate_deg_s


def auto_turn_cost_m(speed_m_s: float, accel_m_s2: float, pivot_rate_deg_s: float, pivot_delay_s: float) -> float:
    """Distance the rover would have driven in the time a 90-degree pivot turn costs."""
    return speed_m_s * pivot_time_lost_s(speed_m_s, accel_m_s2, pivot_rate_deg_s, pivot_delay_s)


@dataclass(frozen=True)
class PivotModel:
    """How the vehicle turns at a waypoint: ArduPilot Rover's WP_SPEED, ATC_ACCEL_MAX, WP_PIVOT_RATE,
    WP_PIVOT_ANGLE (0: it never pivots) and WP_PIVOT_DELAY."""

    speed_m_s: float
    accel_m_s2: float
    pivot_rate_deg_s: float
    pivot_angle_deg: float
    pivot_delay_s: float

    def pivots(self, degrees: float | np.ndarray) -> np.ndarray:
        """Whether a heading change of `degrees` is a pivot (stop, turn in place, go)."""
        return (np.asarray(degrees) > self.pivot_angle_deg) & (self.pivot_angle_deg > 0)

    def lost_s(self, degrees: float | np.ndarray) -> np.ndarray:
        """Seconds a heading change of `degrees` at a waypoint adds to driving straight on."""
        d = np.asarray(degrees, dtype=float)
        pivot = self.speed_m_s / self.accel_m_s2 + self.pivot_delay_s + d / self.pivot_rate_deg_s
        return np.where(self.pivots(d), pivot, CORNER_TIE_S * d / 45.0)

    def start_s(self, degrees: float | np.ndarray) -> np.ndarray:
        """Seconds turning to `degrees` off the start heading adds: standing still, a pivot is the
        rotation and its delay alone."""
        d = np.asarray(degrees, dtype=float)
        return np.where(self.pivots(d), self.pivot_delay_s + d / self.pivot_rate_deg_s, CORNER_TIE_S * d / 45.0)


@dataclass(frozen=True)
class TurnCosts:
    """The search's turn terms over K headings, in cells.

    Attributes:
        change (float64[K, K]): the cost of leaving a cell in heading j after entering it in heading k;
            turning in place at a goal costs the same (the same stop, pivot and go).
        bound (float64[K, N_CLASSES]): a consistent lower bound on the turn cost still to pay from
            heading k towards a goal of each offset class.
        start_of (degrees -> cells): the cost, before the first move, of turning that far off the
            start heading.
    """

    change: np.ndarray
    bound: np.ndarray
    start_of: Callable[[np.ndarray], np.ndarray]

    @classmethod
    def linear(cls, moves: Neighbourhood, turn_cost: float) -> TurnCosts:
        """The paper's p(n): `turn_cost` cells per 90 degrees of heading change."""
        return cls(turn_cost * moves.turn_deg / 90.0, turn_cost * turn_lower_bound_deg(moves.connectivity) / 90.0,
                   lambda degrees: turn_cost * np.asarray(degrees, dtype=float) / 90.0)

    @classmethod
    def travel_time(cls, moves: Neighbourhood, model: PivotModel, resolution: float) -> TurnCosts:
        """The time each heading change loses (PivotModel.lost_s), as cells driven at cruise speed."""
        per_s = model.speed_m_s / resolution
        change = per_s * model.lost_s(moves.turn_deg)
        return cls(change, _bound_for(moves.connectivity, change[0]), lambda degrees: per_s * model.start_s(degrees))

    def start_costs(self, moves: Neighbourhood, start_heading: float | None) -> np.ndarray:
        """What facing each heading costs before the first move: nothing without a start heading."""
        if start_heading is None:
            return np.zeros(moves.connectivity)
        return np.asarray(self.start_of(angle_between(start_heading, moves.compass)), dtype=float)


def _bound_for(connectivity: int, by_angle: np.ndarray) -> np.ndarray:
    """T[k, class] in cells: the least cost of any sequence of heading changes adding up to at least
    the degrees turn_lower_bound_deg says are still needed (subadditive and monotone, so consistent)."""
    step = 360.0 / connectivity
    half = connectivity // 2
    unit = np.asarray(by_angle[: half + 1], dtype=float)  # cost of 0, 1, .., K/2 steps of heading change
    n = 2 * connectivity  # a sweep never exceeds 720 degrees
    best = np.full(n + 1, np.inf)
    best[0] = 0.0
    for u in range(1, n + 1):
        best[u] = min(best[u - j] + unit[j] for j in range(1, min(u, half) + 1))
    least = np.minimum.accumulate(best[::-1])[::-1]  # at least u steps: the cheapest of u or more
    degrees = turn_lower_bound_deg(connectivity)
    return least[np.ceil(degrees / step - 1e-9).astype(int)]


def _sweep_deg(heading: float, targets: list[float]) -> float:
    """Least total rotation that starts at `heading` and faces every target heading once."""
    cw = [(t - heading) % 360.0 for t in targets]
    ccw = [(heading - t) % 360.0 for t in targets]
    best = np.inf
    # The headings faced form an arc: a degrees clockwise and b counter-clockwise of the start.
    for a in [0.0, *cw]:
        for b in [0.0, *ccw]:
            if all(c <= a or w <= b for c, w in zip(cw, ccw, strict=True)):
                best = min(best, 2 * a + b, a + 2 * b)
    return float(best)


def _in_cone(v: tuple[int, int], gens: list[tuple[int, int]]) -> bool:
    """Whether v is a non-negative combination of `gens` (two suffice in the plane)."""
    if v == (0, 0):
        return True
    for sx, sy in gens:
        if sx * v[1] - sy * v[0] == 0 and sx * v[0] + sy * v[1] > 0:
            return True
    for (ax, ay), (bx, by) in combinations(gens, 2):
        c = ax * by - ay * bx
        if c != 0 and (v[0] * by - v[1] * bx) / c >= 0 and (ax * v[1] - ay * v[0]) / c >= 0:
            return True
    return False


def offset_class(dx: int, dy: int) -> int:
    """Index of the goal-offset class of (dx, dy) used by the turn lower-bound table."""
    sx = (dx > 0) - (dx < 0)
    sy = (dy > 0) - (dy < 0)
    adx, ady = abs(dx), abs(dy)
    sc = (adx > ady) - (adx < ady)
    return ((sx + 1) * 3 + (sy + 1)) * 3 + (sc + 1)


def _representative(cls: int) -> tuple[int, int] | None:
    """An offset (dx, dy) of class `cls`, or None if no offset has that class."""
    sx, sy, sc = cls // 9 - 1, (cls // 3) % 3 - 1, cls % 3 - 1
    v = (sx * (2 if sc > 0 else 1), sy * (2 if sc < 0 else 1))
    return v if offset_class(*v) == cls else None


@lru_cache(maxsize=2)
def turn_lower_bound_deg(connectivity: int) -> np.ndarray:
    """Table T[k, class]: least heading change (degrees) still needed from heading k (the paper's
    quadrant idea, used only as a bound)."""
    moves = neighbourhood(connectivity)
    vecs = list(zip(moves.dx.tolist(), moves.dy.tolist(), strict=True))
    table = np.zeros((connectivity, N_CLASSES))
    # By Caratheodory's theorem a spanning set of at most two moves exists, and adding
    # moves never shortens a sweep, so sets of size <= 2 give the exact minimum.
    subsets = [list(c) for r in (0, 1, 2) for c in combinations(range(connectivity), r)]
    for cls in range(N_CLASSES):
        v = _representative(cls)
        if v is None:
            continue
        spanning = [s for s in subsets if _in_cone(v, [vecs[i] for i in s])]
        for k in range(connectivity):
            table[k, cls] = min(_sweep_deg(moves.compass[k], [moves.compass[i] for i in s]) for s in spanning)
    table.setflags(write=False)
    return table
