"""A mission planned: its route on Earth, the waypoints (lat/lon) to upload, and home.

Example:
    >>> from rover_planner.mission.schema import parse_mission
    >>> m = parse_mission("origin: {lat: 52, lon: 4}\\nmap: {size: [5, 5], resolution: 1}\\n"
    ...                   "start: [0, 0]\\ngoal: [4, 4]\\nplanner: {turn_cost_m: 3}", "m.yaml")
    >>> plan = plan_mission(m)
    >>> plan.metrics.turns, plan.metrics.length_m, len(plan.waypoints)
    (1, 8.0, 3)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from rover_planner.common.errors import MissionError
from rover_planner.mission.geo import GeoPoint, cells_to_geo
from rover_planner.mission.schema import Mission
from rover_planner.planning.driven_route import DrivableMarks
from rover_planner.planning.fleet import FleetMember, FleetPlan, plan_fleet
from rover_planner.planning.planner import plan_route
from rover_planner.planning.route import RouteMetrics


@dataclass(frozen=True)
class Waypoint:
    """A turning point of the route: its cell, where that cell's centre is on Earth, and when the vehicle
    is predicted to reach it (seconds from the start, travel_time.py), and whether the leg to it is driven
    backing up (a car where it cannot turn round)."""

    x: int
    y: int
    lat: float
    lon: float
    eta_s: float = 0.0
    backing: bool = False


@dataclass(frozen=True)
class Plan:
    """A planned route over all goals, its measures, and the waypoints to upload."""

    algorithm: str
    connectivity: int
    turn_cost_m: float
    cost: str  # the cost model: time or paper
    cells: np.ndarray
    metrics: RouteMetrics
    waypoints: list[Waypoint]
    expanded: int
    plan_ms: float
    drive: DrivableMarks  # how the waypoints were chosen for the vehicle, and what faults are left
    car_turn_radius_m: float | None = None  # planned over the car lattice with this turn radius; None: grid cells
    heuristic: str = ""  # what the search used (planning/planner.py RoutePlan.heuristic)

    @property
    def backing(self) -> list[bool]:
        """Per waypoint after the start: the leg to it is driven backing up."""
        return [w.backing for w in self.waypoints[1:]]

    @property
    def gears(self) -> list[bool] | None:
        """`backing` for a car's route (its mission says the gear: mission/reversing.py), None for a grid route."""
        return self.backing if self.car_turn_radius_m is not None else None

    @property
    def predicted_travel_s(self) -> float:
        """When the vehicle is predicted to reach the last waypoint, from the start."""
        return self.waypoints[-1].eta_s if self.waypoints else 0.0



def plan_mission(
    mission: Mission,
    algorithm: str | None = None,
    connectivity: int | None = None,
    turn_cost_m: float | str | None = None,
) -> Plan:
    """Plan `mission`, optionally overriding its algorithm, connectivity and turn cost (metres, which
    means the paper's linear cost; "auto" for the vehicle's pivot cost; None keeps the mission's)."""
    t0 = time.perf_counter()
    turn = mission.planner.turn_cost_m if turn_cost_m is None else None if turn_cost_m == "auto" else turn_cost_m
    settings = replace(
        mission.planner,
        algorithm=algorithm or mission.planner.algorithm,
        connectivity=connectivity or mission.planner.connectivity,
        # A turn cost in metres is the paper's linear one.
        cost="paper" if isinstance(turn_cost_m, float | int) else mission.planner.cost,
        turn_cost_m=turn,
    )
    if settings.heuristic == "manhattan" and settings.connectivity == 8:
        raise MissionError(mission.source, "planner.heuristic", "'manhattan'",
                           "over-estimates on 8-connected grids; use octile or auto")
    route = plan_route(mission.grid, mission.start, mission.goals, mission.start_heading, settings, mission.vehicle)
    cells, metrics = route.cells, route.metrics
    points = cells[route.marks]
    geo = cells_to_geo(mission.origin, points, mission.grid.resolution)
    backing = [False, *(route.backing.tolist() if route.backing is not None else [False] * (len(points) - 1))]
    waypoints = [Waypoint(int(x), int(y), p.lat, p.lon, float(t), b)
                 for (x, y), p, t, b in zip(points.tolist(), geo, route.arrivals_s, backing, strict=True)]
    car = mission.vehicle.turn_radius_m if route.primitives is not None else None
    return Plan(settings.algorithm, settings.connectivity, route.turn_cost_m, route.cost, cells, metrics, waypoints,
                route.expanded, (time.perf_counter() - t0) * 1000.0, route.drive, car, route.heuristic)


def home_point(mission: Mission) -> GeoPoint:
    """ArduPilot's home (mission item 0): the start cell's centre at the origin's altitude."""
    p = cells_to_geo(mission.origin, np.array([mission.start]), mission.grid.resolution)[0]
    return GeoPoint(p.lat, p.lon, mission.origin.alt)


def plan_fleet_mission(mission: Mission, connectivity: int | None = None) -> FleetPlan:
    """Every rover of a fleet mission (`vehicles:`) planned together on the map the planner knows
    (planning/fleet.py); NoRouteError names the rover that found no route.

    Example:
        >>> from rover_planner.mission.schema import parse_mission
        >>> m = parse_mission('''
        ... origin: {lat: 52.0, lon: 4.37}
        ... map: {ascii: "......\\\\n.####.\\\\n......", resolution: 1.0}
        ... vehicles:
        ...   - {name: a, start: [0, 0], goal: [5, 2]}
        ...   - {name: b, start: [5, 2], goal: [0, 0]}
        ... ''', "fleet.yaml")
        >>> fleet = plan_fleet_mission(m)
        >>> [r.name for r in fleet.routes], fleet.sum_s >= fleet.lower_bound_s
        (['a', 'b'], True)
    """
    members = [FleetMember(v.name, v.start, tuple(v.goals), v.start_heading, v.vehicle) for v in mission.fleet]
    return plan_fleet(mission.grid.blocked, mission.grid.resolution, members,
                      connectivity=connectivity or mission.planner.connectivity)
