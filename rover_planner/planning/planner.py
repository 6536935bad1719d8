"""From a grid to a route: inflate the map, search every leg, choose the waypoints the vehicle drives.

Pure: numpy arrays and settings in, a RoutePlan out (mission/plan.py puts it on Earth).

Example:
    >>> import numpy as np
    >>> from rover_planner.planning.grid import GridMap
    >>> from rover_planner.planning.settings import PlannerSettings, VehicleSettings
    >>> grid = GridMap(np.zeros((5, 5), dtype=bool), 1.0)
    >>> r = plan_route(grid, (0, 0), [(4, 4)], None, PlannerSettings(turn_cost_m=3), VehicleSettings())
    >>> r.metrics.turns, r.metrics.length_m, r.marks.tolist()
    (1, 8.0, [0, 4, 8])
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rover_planner.common.errors import NoRouteError, PlanningLimitError
from rover_planner.planning.amended_astar import AmendedAStar
from rover_planner.planning.astar import AStar
from rover_planner.planning.car_lattice import (
    CarLattice,
    Primitive,
    car_primitives,
    cusp_marks,
    lattice_metrics,
    primitive_ends,
    reversed_legs,
    reversing_primitives,
    route_marks,
)
from rover_planner.planning.driven_route import DrivableMarks, DriveModel, drivable_marks
from rover_planner.planning.grid import GridMap, inflate, margin_cost
from rover_planner.planning.moves import neighbourhood
from rover_planner.planning.obstacle_map import across_edges, cells_hit, obstacle_points, off_known
from rover_planner.planning.paper_astar import paper_astar
from rover_planner.planning.route import RouteMetrics, move_bearings, route_metrics, turning_point_indices
from rover_planner.planning.search_core import SearchLimits, free_region_size
from rover_planner.planning.settings import PlannerSettings, VehicleSettings
from rover_planner.planning.travel_time import CUSP_HOLD_S, predict_arrivals
from rover_planner.planning.turn_cost import CORNER_TIE_S, PivotModel, TurnCosts, auto_turn_cost_m


@dataclass(frozen=True)
class RoutePlan:
    """Cells visiting every goal in order, their metrics, the expansions, the cost model and what a
    90-degree pivot costs in it, the waypoints among the cells as the vehicle drives them
    (`drive`: marks, re-choices, faults left), and the heuristic(s) the search of the route used
    (SearchResult.heuristic; a tour names each its legs used, in order)."""

    cells: np.ndarray
    metrics: RouteMetrics
    expanded: int
    turn_cost_m: float
    drive: DrivableMarks
    cost: str = "time"
    arrivals_s: np.ndarray = field(default_factory=lambda: np.zeros(0))  # predicted, per waypoint (travel_time.py)
    primitives: np.ndarray | None = None  # a car route's moves (car_lattice.py, `car_table`); None: grid cells
    heuristic: str = ""
    backing: np.ndarray | None = None  # a car route's legs (waypoint i to i + 1): driven backing up; None: no car

    @property
    def marks(self) -> np.ndarray:
        """Indices of the waypoints among the cells; the first is where the rover starts."""
        return self.drive.marks


REROUTES = 3  # searches again with an undrivable stretch closed, at most


def warm_up() -> None:
    """Load every compiled kernel the planners use (compiling once if needed) with tiny searches,
    so that what is timed afterwards is planning alone."""
    free = np.zeros((3, 3), dtype=bool)
    for connectivity in (4, 8):
        AStar(free, connectivity).plan((0, 0), (2, 2))
        AmendedAStar(free, connectivity, 1.0).plan_tour((0, 0), [(2, 2), (0, 2)])
        AmendedAStar(free, connectivity, 1.0, replanning=True).plan((0, 0), (2, 2))
    CarLattice(free, 1.0, 0.0).plan_tour((0, 0), [(2, 2), (0, 2)])
    free_region_size(free, (0, 0), False)
    # The waypoint mending's kernels too (a jog shorter than WP_RADIUS, a cut corner): compiled at the
    # first replan that needs them, they would cost seconds while the rover drives on.
    jog = np.array([[0, 0], [1, 0], [1, 1], [2, 1], [2, 2]])
    drivable_marks(jog, np.arange(5), np.array([4]), free, 1.0, DriveModel(0.1, 1.2, 30.0, 1.0))
    predict_arrivals(jog.astype(float), 0.0, PivotModel(1.0, 1.0, 60.0, 60.0, 0.0))
    # The lidar fusion's too (~60 ms from numba's cache): at the first report the drive would stall for them.
    points = obstacle_points(0.5, 0.5, 0.0, np.array([10]), 5.0, 0.0, 10, 100, True)
    cells_hit(across_edges(points[off_known(points, free, 1.0, 0.05)], (0.5, 0.5), 1.0, 0.05), 1.0, free.shape)


def resolve_turn_cost_m(settings: PlannerSettings, vehicle: VehicleSettings) -> float:
    """The mission's `planner.turn_cost_m`, or the vehicle's pivot cost when it is `auto`."""
    if settings.turn_cost_m is not None:
        return settings.turn_cost_m
    return auto_turn_cost_m(vehicle.speed_m_s, vehicle.accel_m_s2, vehicle.pivot_rate_deg_s, vehicle.pivot_delay_s)


def pivot_model(vehicle: VehicleSettings) -> PivotModel:
    """How the vehicle turns at a waypoint, for the travel-time cost: an Ackermann vehicle never pivots
    (pivot angle 0), whatever WP_PIVOT_ANGLE says."""
    angle = 0.0 if vehicle.steering == "ackermann" else vehicle.pivot_angle_deg
    return PivotModel(vehicle.speed_m_s, vehicle.accel_m_s2, vehicle.pivot_rate_deg_s, angle, vehicle.pivot_delay_s)


def plans_for_a_car(settings: PlannerSettings, vehicle: VehicleSettings) -> bool:
    """Whether the route is searched over the car lattice: an Ackermann vehicle with `amended`. `astar` and
    `paper` plan grid routes with pivot turns whatever the vehicle (the baselines a car route compares with)."""
    return vehicle.steering == "ackermann" and settings.algorithm == "amended"


def car_change_cost(settings: PlannerSettings, vehicle: VehicleSettings, resolution: float) -> float:
    """What a 45-degree heading change costs on the car lattice, in cells: with the time cost next to nothing
    (a car drives its arcs at cruise speed: CORNER_TIE_S only prefers fewer of them), with the paper's cost
    half of `turn_cost_m`, its price of 90 degrees."""
    if settings.cost == "time":
        return CORNER_TIE_S * vehicle.speed_m_s / resolution
    return resolve_turn_cost_m(settings, vehicle) / resolution / 2.0


def car_table(vehicle: VehicleSettings, resolution: float) -> tuple[Primitive, ...]:
    """The car lattice's moves for `vehicle`: backing up too if it may (`vehicle.reverse`); a forward route
    indexes either table alike."""
    radius = vehicle.turn_radius_m / resolution
    return reversing_primitives(radius) if vehicle.reverse else car_primitives(radius)


def car_cusp_cost(vehicle: VehicleSettings, resolution: float) -> float:
    """What a change of gear costs a car, in cells of driving at cruise speed: braking to a stop and
    accelerating again lose speed / accel seconds against driving on, and it holds CUSP_HOLD_S there."""
    return (vehicle.speed_m_s / vehicle.accel_m_s2 + CUSP_HOLD_S) * vehicle.speed_m_s / resolution


def turn_costs(settings: PlannerSettings, vehicle: VehicleSettings, resolution: float) -> TurnCosts:
    """The search's turn terms for the mission's cost model (`planner.cost`)."""
    moves = neighbourhood(settings.connectivity)
    if settings.cost == "time":
        return TurnCosts.travel_time(moves, pivot_model(vehicle), resolution)
    return TurnCosts.linear(moves, resolve_turn_cost_m(settings, vehicle) / resolution)


def planning_grid(grid: GridMap, radius_m: float) -> np.ndarray:
    """The map inflated by the rover radius: cells where the rover's centre may be."""
    return inflate(grid.blocked, radius_m / grid.resolution)


def planning_margin(grid: GridMap, settings: PlannerSettings, vehicle: VehicleSettings) -> np.ndarray:
    """What each cell costs extra for lying within `vehicle.tracking_m` of the rover's clearance."""
    res = grid.resolution
    return margin_cost(grid.blocked, vehicle.radius_m / res, vehicle.tracking_m / res, settings.margin_cost)


def open_way_out(blocked: np.ndarray, grid: GridMap, start: tuple[int, int], radius_m: float) -> None:
    """A rover already inside the clearance zone (drifted there, or an obstacle appeared beside
    it) may drive out: free cells within one clearance of it are opened, obstacles stay shut.
    Its own cell is open even if marked an obstacle: its centre is there (after a collision,
    a lidar mark on the obstacle's edge can fall on it)."""
    x, y = start
    if not blocked[y, x]:
        return
    r = int(np.ceil(radius_m / grid.resolution)) + 1
    y0, x0 = max(0, y - r), max(0, x - r)
    window = blocked[y0 : y + r + 1, x0 : x + r + 1]
    window &= grid.blocked[y0 : y + r + 1, x0 : x + r + 1]
    blocked[y, x] = False


def _place(cell: tuple[int, int]) -> str:
    return f"({cell[0]},{cell[1]})"


def _unreachable_reason(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int], diagonal: bool) -> str:
    """Which of the two is enclosed; '' when one free region holds both (a car may still find no way through)."""
    at_goal = free_region_size(blocked, goal, diagonal)
    at_start = free_region_size(blocked, start, diagonal)
    without_goal = blocked.copy()
    without_goal[goal[1], goal[0]] = True
    if at_goal == at_start and free_region_size(without_goal, start, diagonal) < at_start:
        return ""
    if at_goal <= at_start:
        return f"goal {_place(goal)} is enclosed: its free region of {at_goal} cells does not reach {_place(start)}"
    return f"{_place(start)} is enclosed: its free region of {at_start} cells does not reach goal {_place(goal)}"


def _legs(start: tuple[int, int], goals: list[tuple[int, int]]) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    return list(zip([start, *goals[:-1]], goals, strict=True))


def plan_route(
    grid: GridMap,
    start: tuple[int, int],
    goals: list[tuple[int, int]],
    start_heading: float | None,
    settings: PlannerSettings,
    vehicle: VehicleSettings,
    start_m: tuple[float, float] | None = None,
) -> RoutePlan:
    """Plan a route from `start` over `goals`; its waypoints are the turning points and goals, mended
    where the vehicle, following them, would cut a corner or skip a short leg into an obstacle
    (driven_route.py). `start_m` is where in its cell the rover stands (default: the centre).

    `amended` optimises the whole tour at once (the heading at each goal couples the legs), for an
    Ackermann vehicle (`vehicle.steering`) over the car lattice (car_lattice.py), its waypoints on the arcs;
    `astar` legs are independent; `paper` carries the heading from leg to leg, as a robot
    running it goal after goal would. Both plan pivot turns whatever the vehicle.
    """
    turn_cost_m = resolve_turn_cost_m(settings, vehicle)
    turn_cells = turn_cost_m / grid.resolution
    turns = turn_costs(settings, vehicle, grid.resolution)
    blocked = planning_grid(grid, vehicle.radius_m)
    open_way_out(blocked, grid, start, vehicle.radius_m)
    for goal in goals:
        if blocked[goal[1], goal[0]]:
            raise NoRouteError(f"goal {_place(goal)} is within the rover's clearance of an obstacle (vehicle.radius_m)")
    limits = SearchLimits(settings.max_planning_time_s, settings.max_expansions)
    model = DriveModel.of(vehicle, grid.resolution)
    margin = planning_margin(grid, settings, vehicle)
    table = car_table(vehicle, grid.resolution) if plans_for_a_car(settings, vehicle) else ()
    route, prims, expanded, heuristic = _search(blocked, margin, grid, start, goals, start_heading, settings, vehicle,
                                                turns, turn_cells, limits)
    drive = _drivable(route, prims, table, goals, grid, model, start_m)
    # A leg no choice of the route's waypoints drives clear (a one-cell jog beside a pillar, too short
    # to be driven, too tight to be cut; a pivot whose overshoot is carried into a rack's end): search
    # again with that stretch of route closed, and keep the new route if the vehicle drives it with
    # fewer faults.
    for _ in range(REROUTES):
        if not drive.faults:
            break
        closed = blocked.copy()
        keep = {start, *goals}
        for a, b in drive.faulty:
            for x, y in route[a + 1 : b + 1].tolist():
                if (x, y) not in keep:
                    closed[y, x] = True
        try:
            other, other_prims, more, other_heuristic = _search(closed, margin, grid, start, goals, start_heading,
                                                                settings, vehicle, turns, turn_cells, limits)
        except NoRouteError:
            break
        expanded += more
        other_drive = _drivable(other, other_prims, table, goals, grid, model, start_m)
        if (other_drive.faults, other_drive.intrusion_m) >= (drive.faults, drive.intrusion_m):
            break
        route, prims, drive, blocked, heuristic = other, other_prims, other_drive, closed, other_heuristic
    # Every algorithm's route is measured by the mission's cost, so that their figures compare; a car
    # route by the arcs it drives, not by the staircase of its cells.
    if prims is not None:
        metrics = lattice_metrics(prims, table, grid.resolution,
                                  car_change_cost(settings, vehicle, grid.resolution) * grid.resolution,
                                  car_cusp_cost(vehicle, grid.resolution) * grid.resolution)
    else:
        model = pivot_model(vehicle) if settings.cost == "time" else None
        metrics = route_metrics(route, grid.resolution, turn_cost_m, start_heading, model)
    points = (route[drive.marks] + 0.5) * grid.resolution
    if start_m is not None:
        points[0] = start_m
    backing = reversed_legs(drive.marks, prims, table) if prims is not None else None
    arrivals = predict_arrivals(points, start_heading, pivot_model(vehicle), backing)
    return RoutePlan(route, metrics, expanded, turn_cost_m, drive, settings.cost, arrivals, prims, heuristic, backing)


def _search(
    blocked: np.ndarray,
    margin: np.ndarray,
    grid: GridMap,
    start: tuple[int, int],
    goals: list[tuple[int, int]],
    start_heading: float | None,
    settings: PlannerSettings,
    vehicle: VehicleSettings,
    turns: TurnCosts,
    turn_cells: float,
    limits: SearchLimits,
) -> tuple[np.ndarray, np.ndarray | None, int, str]:
    """The route's cells over `blocked` by the mission's algorithm, its car-lattice primitives (None for a
    grid route), the expansions and the heuristics it took (each used once, in the order of the legs);
    `margin` is each cell's extra cost; `turns` prices heading changes for amended, `turn_cells` per 90
    degrees for the paper's literal method (which knows no margin)."""
    car = plans_for_a_car(settings, vehicle)
    diagonal = settings.connectivity == 8 or car
    try:
        if car:
            # Forward only first: a car backs up only where the map leaves no other way (a dead end it
            # cannot turn round in); then the lattice that reverses is searched.
            radius = vehicle.turn_radius_m / grid.resolution
            change = car_change_cost(settings, vehicle, grid.resolution)
            forward = CarLattice(blocked, radius, change, cell_cost=margin)
            tour, reached = forward.plan_tour(start, goals, start_heading, limits)
            if tour is None and vehicle.reverse:
                backing = CarLattice(blocked, radius, change, cell_cost=margin,
                                     cusp_cost=car_cusp_cost(vehicle, grid.resolution))
                tour, reached = backing.plan_tour(start, goals, start_heading, limits)
            if tour is None:
                here, goal = _legs(start, goals)[reached]
                how = "even backing up" if vehicle.reverse else "forward (vehicle.reverse is false)"
                raise NoRouteError(_unreachable_reason(blocked, here, goal, diagonal) or
                                   f"no route a car turning no tighter than {vehicle.turn_radius_m:g} m "
                                   f"(vehicle.turn_radius_m) can drive from {_place(here)} to goal {_place(goal)}, "
                                   f"{how}")
            return tour.cells, tour.primitives, tour.expanded, tour.heuristic
        if settings.algorithm == "amended":
            planner = AmendedAStar(blocked, settings.connectivity, turns, settings.heuristic, cell_cost=margin)
            tour, reached = planner.plan_tour(start, goals, start_heading, limits)
            if tour is None:
                here, goal = _legs(start, goals)[reached]
                raise NoRouteError(_unreachable_reason(blocked, here, goal, diagonal))
            return tour.cells, None, tour.expanded, tour.heuristic
        pieces = [np.array([start], dtype=np.int64)]
        heading, expanded, used = start_heading, 0, {}
        astar = None
        if settings.algorithm == "astar":
            astar = AStar(blocked, settings.connectivity, settings.heuristic, cell_cost=margin)
        for here, goal in _legs(start, goals):
            if astar is not None:
                leg = astar.plan(here, goal, limits)
            else:
                leg = paper_astar(blocked, here, goal, settings.connectivity, turn_cells, heading, limits)
            if leg is None:
                raise NoRouteError(_unreachable_reason(blocked, here, goal, diagonal))
            expanded += leg.expanded
            used[leg.heuristic] = None
            pieces.append(leg.cells[1:])
            if len(leg.cells) > 1:
                heading = float(move_bearings(leg.cells[-2:])[0])
        return np.concatenate(pieces), None, expanded, ", ".join(used)
    except MemoryError:
        states = "over the car lattice" if car else \
            f"({'with headings, ' if settings.algorithm == 'amended' else ''}{settings.connectivity}-connected)"
        raise PlanningLimitError(f"not enough memory to search a {grid.width}x{grid.height} map {states}") from None


def _drivable(route: np.ndarray, prims: np.ndarray | None, table: tuple[Primitive, ...], goals: list[tuple[int, int]],
              grid: GridMap, model: DriveModel, start_m: tuple[float, float] | None) -> DrivableMarks:
    """The waypoints of `route` the vehicle drives clear, starting from its turning points: for a car route
    (`prims` over `table`) the ends of the primitives that begin or end a heading change, so that the
    straight legs between them follow the arcs. Goals are waypoints even when the route runs straight
    through them (a car route's where a primitive ends on them: its arcs may cross a goal on the way), and so
    are a car route's cusps."""
    cusps = np.zeros(0, dtype=np.int64)
    if prims is None:
        corners, ends = turning_point_indices(route), range(len(route))
    else:
        corners = np.union1d([0, len(route) - 1], route_marks(prims, table))
        ends = np.concatenate([[0], primitive_ends(prims, table)]).tolist()
        # Where the gear changes stays a waypoint whatever the mending does: a leg is driven in one gear.
        cusps = cusp_marks(prims, table)
    cells = route.tolist()
    goal_at, i = [], 0
    for n in ends:
        while i < len(goals) and tuple(cells[n]) == goals[i]:
            goal_at.append(n)
            i += 1
    keep = np.union1d(goal_at, cusps).astype(np.int64)
    return drivable_marks(route, np.union1d(corners, keep), keep, grid.blocked, grid.resolution, model, start_m)
