"""Planning a fleet: routes for several rovers in one map that never bring two of them too close,
each timed by its own motion model.

Prioritized planning (Erdmann and Lozano-Perez 1987; Silver 2005): the rovers are planned one
after another, each around the ones planned before it, whose motion is kept in a reservation
table. Each rover's search is the compiled Safe Interval Path Planning of sipp.py over (cell,
heading, safe interval), priced by the single rover's travel-time model (turn_cost.py: cells at
cruise speed, pivots, the start heading; a wait its length plus the stop and restart), so each
route is the fastest around the ones before it, and a rover alone gets exactly what the
single-rover travel-time search gives (tests/test_fleet.py checks both against a Dijkstra).

Conflicts: two rovers conflict when their centres come within `radius_a + radius_b + gap_m`.
A rover holds its cell from the moment it starts moving into it until it has arrived in the
next one (so during a move, both cells), and its last goal for ever. Two rovers conflict in
the plan when they hold cells closer than that distance plus the longest move (a centre is
never further than that from a cell it holds) at the same time; a plan without such conflicts
keeps them apart at every instant (`fleet_conflicts` checks that by sampling, independently).
Prioritized planning reserves, for each planned rover, every cell within that distance of a
cell it holds, for that time; rovers not yet planned hold their start cells for `start_hold_s`.
When a rover finds no route (or only after `max_expansions`), it is moved to the front of the
order and the fleet planned again (priority escalation). The first order, longest route alone
first, is seldom the best: a few swaps of two rovers' priorities are tried, each kept where the
sum of travel times falls (hill-climbing, Bennewitz et al. 2002). Priorities cannot solve everything:
in a head-on swap down a corridor with a bay, whichever rover goes first drives straight
through and the other is trapped. After `max_restarts` escalations, conflict-based search
(CBS, Sharon et al. 2015) takes over: from every rover's route alone, the first encounter of
two (every instant their routes conflict there) is resolved both ways, one giving way to the
other (kept out of reach of every cell the other holds in it, for as long as it holds it: as
CCBS's unsafe intervals, taken whole), lowest sum of travel times first, the same SIPP as the
low level. Giving way per encounter rather than per instant is not CBS's exact branching, so
the result is conflict-free but not proven the least sum; the benchmark measures the gap to
the lower bound.

Example (two rovers swapping the ends of a corridor with a two-cell bay off its middle):
    >>> free = np.zeros((3, 7), dtype=bool); free[0, :] = True; free[1:, 3] = True
    >>> plan = plan_fleet(~free, 1.0, [FleetMember("a", (0, 0), ((6, 0),)), FleetMember("b", (6, 0), ((0, 0),))],
    ...                   gap_m=0.5)
    >>> [r.cells[-1].tolist() for r in plan.routes], round(plan.sum_s - plan.lower_bound_s, 1) > 0
    ([[6, 0], [0, 0]], True)
    >>> fleet_conflicts(plan, 0.5)
    []
"""

from __future__ import annotations

import heapq
import math
import random
import time
from dataclasses import dataclass, field

import numpy as np

from rover_planner.common.errors import NoRouteError
from rover_planner.planning.grid import GridMap
from rover_planner.planning.moves import Neighbourhood, neighbourhood
from rover_planner.planning.planner import open_way_out, planning_grid
from rover_planner.planning.settings import VehicleSettings
from rover_planner.planning.sipp import MAX_EXPANDED, Reservations, SafeIntervalSearch

INF = math.inf
EPS = 1e-9
START_HOLD_S = 5.0  # how long a rover not yet planned is taken to hold its start cell
MAX_RESTARTS = 4  # priority escalations before conflict-based search takes over
MAX_NODES = 2000  # conflict-based search nodes before the fleet counts as unplannable
IMPROVE_TRIES = 5  # priority swaps tried on a prioritized plan (warehouse_fleet10: sum 1.165x -> 1.097x the bound)
# A conflict-based search constraint on a rover: keep out of the conflict distance of cell (x, y), which rover j
# holds, from one time until another.
_Keep = tuple[int, int, int, float, float]


@dataclass(frozen=True)
class FleetMember:
    """One rover of the fleet.

    Attributes:
        name (str): what reports call it.
        start (tuple[int, int]): its cell (x, y) at time 0.
        goals (tuple[tuple[int, int], ...]): cells it visits in order; it stays on the last (none: on its
            start, making way for others if it must).
        start_heading (float | None, None): its compass heading at the start; None: any.
        vehicle (VehicleSettings, default VehicleSettings()): its footprint radius and motion.
    """

    name: str
    start: tuple[int, int]
    goals: tuple[tuple[int, int], ...]
    start_heading: float | None = None
    vehicle: VehicleSettings = field(default_factory=VehicleSettings)


@dataclass
class TimedRoute:
    """A rover's route in time: at `cells[i]` from `arrive_s[i]` until `leave_s[i]` (then moving to cell i+1).

    Attributes:
        name (str): the member's name.
        cells (int[N, 2]): the cells (x, y), start first.
        arrive_s (float[N]): when its centre reaches each cell (0 at the start).
        leave_s (float[N]): when it starts the move out of each cell (inf at the last).
        travel_s (float): when it reaches its last goal.
        alone_s (float): the same with no other rover in the map: its lower bound.
        waits_s (float): time spent waiting for other rovers (travel_s - alone_s need not equal it: a
            detour costs time too).
        expanded (int): states the search expanded.
    """

    name: str
    cells: np.ndarray
    arrive_s: np.ndarray
    leave_s: np.ndarray
    travel_s: float
    alone_s: float
    waits_s: float
    expanded: int

    def position(self, t: float) -> tuple[float, float]:
        """Where the centre is at time `t`, in cells (moving at an even pace between cells)."""
        i = int(np.searchsorted(self.arrive_s, t, side="right")) - 1
        if i < 0:
            return float(self.cells[0, 0]), float(self.cells[0, 1])
        if t <= self.leave_s[i] or i + 1 >= len(self.cells):
            return float(self.cells[i, 0]), float(self.cells[i, 1])
        f = (t - self.leave_s[i]) / (self.arrive_s[i + 1] - self.leave_s[i])
        (x0, y0), (x1, y1) = self.cells[i], self.cells[i + 1]
        return float(x0 + f * (x1 - x0)), float(y0 + f * (y1 - y0))


@dataclass
class FleetPlan:
    """Every rover's timed route, in the members' order, and the fleet's figures.

    Attributes:
        routes (list[TimedRoute]): one per member, in the order given.
        order (list[int]): the priority order that succeeded (indices into the members).
        sum_s (float): the sum of the rovers' travel times (the objective).
        makespan_s (float): when the last rover reaches its last goal.
        lower_bound_s (float): the sum of each rover's travel time alone.
        restarts (int): priority escalations it took.
        method (str): `prioritized`, or `conflict-based` where priorities failed.
        planning_s (float): wall seconds spent planning.
        radii_m (list[float]): each member's footprint radius (for fleet_conflicts).
        resolution (float): metres per cell.
    """

    routes: list[TimedRoute]
    order: list[int]
    sum_s: float
    makespan_s: float
    lower_bound_s: float
    restarts: int
    method: str
    planning_s: float
    radii_m: list[float]
    resolution: float


def conflict_cells(radii_m: float | np.ndarray, gap_m: float, resolution: float,
                   moves: Neighbourhood) -> float | np.ndarray:
    """The distance in cells between two cells that two rovers (their radii summed: `radii_m`) may not hold at
    once: a centre is never further than a move from a cell it holds."""
    return (radii_m + gap_m) / resolution + float(moves.step.max())


def _disk(distance_cells: float) -> np.ndarray:
    """Offsets (dx, dy) of the cells whose centres lie within `distance_cells` of a cell's centre."""
    r = math.ceil(distance_cells)
    dy, dx = np.mgrid[-r:r + 1, -r:r + 1]
    inside = np.hypot(dx, dy) < distance_cells
    return np.stack([dx[inside], dy[inside]], axis=1)


def plan_fleet(blocked: np.ndarray, resolution: float, members: list[FleetMember], *, connectivity: int = 4,
               gap_m: float = 0.3, start_hold_s: float = START_HOLD_S, max_expansions: int = MAX_EXPANDED,
               max_restarts: int = MAX_RESTARTS, max_nodes: int = MAX_NODES, max_s: float = INF,
               improve_tries: int = IMPROVE_TRIES) -> FleetPlan:
    """Timed routes for `members` on the map `blocked[y, x]` (cells of `resolution` metres) that keep every
    two rovers' centres at least their radii plus `gap_m` apart; raises NoRouteError naming the rover that
    found none (alone, or around the others).

    Prioritized planning first (the rovers with the longest routes alone first); where that fails after
    `max_restarts` priority escalations, conflict-based search (CBS, Sharon et al. 2015): from every rover's
    route alone, the first encounter of two is resolved both ways (one gives way to the other there), least
    sum of travel times first.

    Parameters:
        blocked (bool[H, W]): obstacles (each rover's footprint is inflated onto it here).
        resolution (float): metres per cell.
        members (list[FleetMember]): the rovers; routes come back in this order.
        connectivity (int, 4): 4 or 8 neighbours.
        gap_m (float, 0.3): clearance kept between two footprints, for the vehicles' tracking error.
        start_hold_s (float, START_HOLD_S): how long a rover not yet planned holds its start cell.
        max_expansions (int, MAX_EXPANDED): per rover and search.
        max_restarts (int, MAX_RESTARTS): priority escalations before conflict-based search.
        max_nodes (int, MAX_NODES): conflict-based search nodes before giving up.
        max_s (float, inf): seconds of conflict-based search before giving up (a service's fleet stands
            meanwhile).
        improve_tries (int, IMPROVE_TRIES): priority swaps tried on a prioritized plan, each kept where it
            lowers the sum of travel times (`_Fleet.improve`).
    """
    t0 = time.perf_counter()
    fleet = _Fleet(np.asarray(blocked, dtype=bool), resolution, members, neighbourhood(connectivity), gap_m,
                   max_expansions)
    routes, order, restarts = fleet.prioritized(start_hold_s, max_restarts)
    method = "prioritized"
    if routes is not None:
        routes, order = fleet.improve(routes, order, start_hold_s, improve_tries)
    else:
        routes, method = fleet.conflict_based(max_nodes, t0 + max_s), "conflict-based"
    return FleetPlan(routes, order, sum(r.travel_s for r in routes), max(r.travel_s for r in routes),
                     float(sum(fleet.alone)), restarts, method, time.perf_counter() - t0,
                     [m.vehicle.radius_m for m in members], resolution)


class _Fleet:
    """The members, their free cells, their routes alone and the conflict distances between them."""

    def __init__(self, blocked: np.ndarray, resolution: float, members: list[FleetMember], moves: Neighbourhood,
                 gap_m: float, max_expansions: int) -> None:
        self.members, self.moves, self.resolution, self.max_expansions = members, moves, resolution, max_expansions
        grid = GridMap(blocked, resolution)
        self.frees = []
        for m in members:
            inflated = planning_grid(grid, m.vehicle.radius_m)
            open_way_out(inflated, grid, tuple(m.start), m.vehicle.radius_m)  # one that stopped too near may leave
            self.frees.append(~inflated)
        self.h, self.w = blocked.shape
        for m, free in zip(members, self.frees, strict=True):
            for cell, what in [(m.start, "start"), *((g, "goal") for g in m.goals)]:
                x, y = cell
                if not (0 <= x < self.w and 0 <= y < self.h) or not free[y, x]:
                    raise NoRouteError(f"{m.name}: {what} {list(cell)} is inside an obstacle (or off the map)")
        for what, cells in (("starts", [tuple(m.start) for m in members]),
                            ("ends", [tuple(m.goals[-1]) if m.goals else tuple(m.start) for m in members])):
            for i, cell in enumerate(cells):
                if cell in cells[:i]:
                    raise NoRouteError(f"{members[i].name}: {what} on the same cell as "
                                       f"{members[cells.index(cell)].name}, {list(cell)}")
        reach = float(moves.step.max())
        r = [m.vehicle.radius_m for m in members]
        # Conflict distance in cells between each two rovers, and the reservation disk of each (against the
        # widest rover).
        self.apart = conflict_cells(np.add.outer(r, r), gap_m, resolution, moves)
        ends = np.array([m.goals[-1] if m.goals else m.start for m in members], dtype=float).reshape(-1, 2)
        for i in range(len(members)):
            for j in range(i):
                if math.dist(ends[i], ends[j]) < self.apart[i, j]:  # both stay there for ever: no plan can have it
                    raise NoRouteError(f"{members[i].name}: its end {ends[i].astype(int).tolist()} is "
                                       f"{math.dist(ends[i], ends[j]) * resolution:.2f} m from {members[j].name}'s, "
                                       f"{ends[j].astype(int).tolist()}: two rovers cannot both stay there (they "
                                       f"need {self.apart[i, j] * resolution:.2f} m)")
        self.disks = [_disk((ri + max(r) + gap_m) / resolution + reach) for ri in r]
        self.pair_disks = [[_disk(d) for d in row] for row in self.apart]
        self.searches = [SafeIntervalSearch(free, moves, m.vehicle, resolution, m.start_heading, max_expansions)
                         for m, free in zip(members, self.frees, strict=True)]
        self.alone: list[float] = []
        self.alone_routes: list[TimedRoute] = []
        for i, m in enumerate(members):
            route = self._plan(i, self._held())
            if route is None:
                raise NoRouteError(f"{m.name}: no route to its goals even with no other rover in the map")
            route.alone_s = route.travel_s
            self.alone_routes.append(route)
            self.alone.append(route.travel_s)

    def _held(self) -> Reservations:
        return Reservations(self.w * self.h)

    def _plan(self, i: int, reserved: Reservations) -> TimedRoute | None:
        """Rover i's fastest route around `reserved`, or None."""
        m = self.members[i]
        route = self.searches[i].plan(tuple(m.start), [tuple(g) for g in m.goals] or [tuple(m.start)], reserved)
        if route is None:
            return None
        alone = self.alone[i] if i < len(self.alone) else math.nan
        return TimedRoute(m.name, route.cells, route.arrive_s, route.leave_s, route.travel_s, alone, route.waits_s,
                          route.expanded)

    def prioritized(self, start_hold_s: float, max_restarts: int) -> tuple[list[TimedRoute] | None, list[int], int]:
        """Routes planned one after another around the ones before (priority escalation where one finds
        none); None after `max_restarts` escalations. Also the order and the escalations tried."""
        order = sorted(range(len(self.members)), key=lambda i: -self.alone[i])  # least slack first
        for restarts in range(max_restarts + 1):
            routes, failed = self._in_order(order, start_hold_s)
            if failed is None:
                return [routes[i] for i in range(len(self.members))], order, restarts
            if order[0] == failed:
                break
            order = [failed, *(i for i in order if i != failed)]
        return None, order, restarts

    def improve(self, routes: list[TimedRoute], order: list[int], start_hold_s: float,
                tries: int) -> tuple[list[TimedRoute], list[int]]:
        """Hill-climbing on the priority order (Bennewitz, Burgard and Thrun 2002): the priorities of two rovers
        swapped at random (seeded, so the same plan comes on any machine), the fleet planned again from the
        first of them on, the new routes kept when the sum of travel times falls; `tries` swaps."""
        n = len(self.members)
        rng = random.Random(0)
        best = dict(enumerate(routes))
        best_s = sum(r.travel_s for r in routes)
        for _ in range(tries if n > 1 else 0):
            a, b = sorted(rng.sample(range(n), 2))
            swapped = list(order)
            swapped[a], swapped[b] = swapped[b], swapped[a]
            got, failed = self._in_order(swapped, start_hold_s, best, a)
            got_s = sum(r.travel_s for r in got.values())
            if failed is None and got_s < best_s - EPS:
                best, best_s, order = got, got_s, swapped
        return [best[i] for i in range(n)], order

    def _in_order(self, order: list[int], start_hold_s: float, kept: dict[int, TimedRoute] | None = None,
                  start: int = 0) -> tuple[dict[int, TimedRoute], int | None]:
        """Each rover of `order` planned around the ones before it (rovers not planned yet at their starts for
        `start_hold_s`), those of order[:start] keeping their routes in `kept`: the routes, and the rover that
        found none (None: every one did)."""
        routes = {i: (kept or {})[i] for i in order[:start]}
        planned = self._held()  # what the routes planned so far hold
        for i in order[:start]:
            planned.extend(self._holding(i, routes[i]))
        for n in range(start, len(order)):
            i = order[n]
            reserved = self._held()
            reserved.extend(planned)
            for j in order[n + 1:]:  # not planned yet: at its start for a while
                sx, sy = self.members[j].start
                _reserve_cells(reserved, self.disks[j], np.array([sx]), np.array([sy]), self.w, self.h,
                               np.zeros(1), np.full(1, start_hold_s))
            route = self._plan(i, reserved)
            if route is None:
                return routes, i
            routes[i] = route
            planned.extend(self._holding(i, route))
        return routes, None

    def _holding(self, i: int, route: TimedRoute) -> Reservations:
        """What rover i's route keeps from the others: every cell within reach of one it holds, while it does."""
        held = self._held()
        _reserve_cells(held, self.disks[i], *route.cells.T, self.w, self.h, *occupancy(route)[1:])
        return held.compact()

    def conflict_based(self, max_nodes: int, until: float = INF) -> list[TimedRoute]:
        """CBS from every rover's route alone; NoRouteError after `max_nodes` nodes or at `until`
        (time.perf_counter)."""
        root = list(self.alone_routes)
        heap: list[tuple[float, int, list[TimedRoute], dict[int, list[_Keep]]]] = [
            (sum(r.travel_s for r in root), 0, root, {})]
        pushed = 1
        while heap and pushed <= max_nodes:
            if time.perf_counter() > until:
                raise NoRouteError(f"no conflict-free routes for the fleet found in {pushed} search nodes, the time "
                                   f"allowed ({', '.join(m.name for m in self.members)})")
            _, _, routes, constraints = heapq.heappop(heap)
            conflict = self.first_conflict(routes)
            if conflict is None:
                return routes
            for i, keeps in conflict:
                mine = [*constraints.get(i, []), *keeps]
                reserved = self._held()
                for x, y, j, a, b in mine:
                    _reserve_cells(reserved, self.pair_disks[i][j], np.array([x]), np.array([y]), self.w, self.h,
                                   np.array([a]), np.array([b]))
                route = self._plan(i, reserved)
                if route is None:
                    continue
                child = list(routes)
                child[i] = route
                heapq.heappush(heap, (sum(r.travel_s for r in child), pushed, child, {**constraints, i: mine}))
                pushed += 1
        raise NoRouteError(f"no conflict-free routes for the fleet within {max_nodes} search nodes "
                           f"({', '.join(m.name for m in self.members)})")

    def first_conflict(self, routes: list[TimedRoute]) -> tuple[tuple[int, list[_Keep]], ...] | None:
        """The two rovers whose routes conflict first (hold cells closer than their conflict distance at the
        same time), and the two ways to resolve that encounter: each kept that far from every cell the other
        holds in it, for as long as it holds it (the one gives way to the other there); None if none conflict.

        Resolving a whole encounter at once, rather than its first instant, is what keeps the search small
        where rovers close on each other down a corridor: the first instant alone is resolved by a wait as
        short as one cell's hold, and the next instant conflicts again."""
        occ = [occupancy(r) for r in routes]
        best = None
        for a in range(len(routes)):
            for b in range(a + 1, len(routes)):
                (ca, a0, a1), (cb, b0, b1) = occ[a], occ[b]
                close = np.hypot(*(ca[:, None, :] - cb[None, :, :]).transpose(2, 0, 1)) < self.apart[a, b]
                both = close & (a0[:, None] < b1[None, :]) & (b0[None, :] < a1[:, None])
                if not both.any():
                    continue
                first = float(np.min(np.where(both, np.maximum(a0[:, None], b0[None, :]), INF)))
                if best is None or first < best[0]:
                    best = (first, a, b, both)
        if best is None:
            return None
        _, a, b, both = best
        (ca, a0, a1), (cb, b0, b1) = occ[a], occ[b]
        ia, ib = np.nonzero(both.any(axis=1))[0], np.nonzero(both.any(axis=0))[0]
        return ((a, [(int(cb[k, 0]), int(cb[k, 1]), b, float(b0[k]), float(b1[k])) for k in ib]),
                (b, [(int(ca[k, 0]), int(ca[k, 1]), a, float(a0[k]), float(a1[k])) for k in ia]))


def occupancy(route: TimedRoute) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What `route` holds: each cell from the start of the move into it to the end of the move out of it (the
    start from 0, the last for ever), as (cells, from, until)."""
    t0 = np.concatenate([[0.0], route.leave_s[:-1]])
    t1 = np.concatenate([route.arrive_s[1:], [INF]])
    return route.cells, t0, t1


def _reserve_cells(reserved: Reservations, disk: np.ndarray, xs: np.ndarray, ys: np.ndarray, w: int, h: int,
                   t0: np.ndarray, t1: np.ndarray) -> None:
    """Hold every cell within `disk` of each cell (xs[i], ys[i]) from t0[i] until t1[i]."""
    cx, cy = (disk[None, :, 0] + xs[:, None]).ravel(), (disk[None, :, 1] + ys[:, None]).ravel()
    a, b = np.repeat(t0, len(disk)), np.repeat(t1, len(disk))
    ok = (cx >= 0) & (cx < w) & (cy >= 0) & (cy < h)
    reserved.add(cy[ok] * w + cx[ok], a[ok], b[ok])


def fleet_conflicts(plan: FleetPlan, gap_m: float, step_s: float = 0.02) -> list[tuple[str, str, float, float]]:
    """Every pair of rovers whose centres come closer than their radii plus `gap_m`, sampled every `step_s`
    seconds of the plan (independently of how it was planned): (name, name, time, distance m) at their
    closest; [] when none do."""
    out = []
    times = np.arange(0.0, plan.makespan_s + step_s, step_s)
    tracks = [np.array([r.position(float(t)) for t in times]) for r in plan.routes]
    for a in range(len(plan.routes)):
        for b in range(a + 1, len(plan.routes)):
            d = np.hypot(*(tracks[a] - tracks[b]).T) * plan.resolution
            k = int(np.argmin(d))
            if d[k] < plan.radii_m[a] + plan.radii_m[b] + gap_m - EPS:
                out.append((plan.routes[a].name, plan.routes[b].name, float(times[k]), float(d[k])))
    return out
