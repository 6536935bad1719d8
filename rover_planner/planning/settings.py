"""The planner's parameters and the vehicle model it plans for.

A mission file's `planner:` and `vehicle:` sections fill these (mission/schema.py checks the
values); the planning core reads nothing else.

Example:
    >>> v = VehicleSettings(radius_m=0.3)
    >>> v.acceptance_radius_m(0.25), PlannerSettings().algorithm
    (0.125, 'amended')
"""

from __future__ import annotations

from dataclasses import dataclass

ALGORITHMS = ("amended", "astar", "paper")
# ArduPilot Rover SITL (rover-skid, default tuning) came to rest past a pivot waypoint by up to 0.26 m
# at WP_SPEED 0.75 m/s, 0.40-0.44 m at 1.5 and 0.46-0.49 m at 3 (docs/ardupilot.md): the lag of its
# position controller, a distance plus a time at speed. This bounds them all.
STOP_OVERSHOOT_M = 0.25
STOP_OVERSHOOT_S = 0.085
STEERINGS = ("skid", "ackermann")


@dataclass(frozen=True)
class PlannerSettings:
    """How to search.

    Attributes:
        algorithm (str, "amended"): one of ALGORITHMS; `amended` is exact f = g + h + p over
            (cell, heading), `astar` the shortest route with turns ignored, `paper` the paper's
            literal quadrant method.
        connectivity (int, 4): 4 (the paper's) or 8 neighbours.
        cost (str, "time"): what a route costs (turn_cost.py): `time`, its travel time, a pivot above
            `vehicle.pivot_angle_deg` costing the stop, the turn and the restart and a gentler corner
            next to nothing; or `paper`, the paper's p(n), `turn_cost_m` per 90 degrees of heading change.
            `astar` ignores turns either way; `paper` (the algorithm) always uses the paper's cost.
        turn_cost_m (float | None, None): with cost `paper`, the cost of a 90-degree heading change in
            metres of driving; None derives it from the vehicle's pivot time (turn_cost.py).
        heuristic (str, "auto"): `auto`, `euclidean`, `manhattan` (4-connected only) or `octile`;
            all admissible, so the choice changes the search effort, never the route's cost. `auto` is
            the tightest for the moves (Manhattan, octile); `amended` switches from it to exact
            distances from a reverse search (the distance field) when its search runs long.
        margin_cost (float, 2.0): what a cell at the edge of the rover's clearance costs extra, in
            cells of driving, falling linearly to 0 at `vehicle.tracking_m` beyond it (grid.margin_cost);
            0 lets routes hug the inflated obstacles.
        max_planning_time_s (float, 30.0): give up a search after this long (checked every few ms).
        max_expansions (int, 50_000_000): give up a search after this many expanded states.
    """

    algorithm: str = "amended"
    connectivity: int = 4
    cost: str = "time"
    turn_cost_m: float | None = None
    heuristic: str = "auto"
    margin_cost: float = 2.0
    max_planning_time_s: float = 30.0
    max_expansions: int = 50_000_000


@dataclass(frozen=True)
class VehicleSettings:
    """The rover: its footprint and the ArduPilot Rover parameters that set how it drives waypoints.

    Attributes:
        radius_m (float, 0.0): footprint radius; obstacles are inflated by it, so routes keep clearance.
        speed_m_s (float, 2.0): cruise speed (WP_SPEED).
        accel_m_s2 (float, 1.0): acceleration (ATC_ACCEL_MAX).
        pivot_rate_deg_s (float, 60.0): turn rate of a pivot (WP_PIVOT_RATE).
        pivot_angle_deg (float, 60.0): heading changes above this stop and pivot; gentler ones are
            cut as a curve (WP_PIVOT_ANGLE).
        pivot_delay_s (float, 0.0): the pause after a pivot (WP_PIVOT_DELAY).
        wp_radius_m (float | None, None): a waypoint this near counts as reached (WP_RADIUS); None is
            half a cell.
        tracking_m (float, 0.3): how far the vehicle may stray from the line it is told to follow;
            routes keep this much more clearance than `radius_m` where the map leaves room (ArduPilot
            Rover, skid or Ackermann, strayed up to about 0.3 m from the warehouse's legs at 1.5 m/s).
        overshoot_m (float | None, 0.0): how far past a waypoint where it stops (to pivot, or at the end)
            the vehicle comes to rest; after a pivot it runs that far off the next leg for several metres
            (driven_route.py keeps both clear). 0: it stops on the waypoint, as the bundled simulator
            does. None (`auto` in a mission): `STOP_OVERSHOOT_M` + `STOP_OVERSHOOT_S` x `speed_m_s`, what
            ArduPilot Rover SITL (skid-steer, default tuning) did at worst.
        steering (str, "skid"): `skid` pivots on the spot (the pivot parameters apply); `ackermann` steers
            like a car and cannot: `amended` then plans over the car lattice (car_lattice.py), arcs of at
            least `turn_radius_m` and no turning on the spot, while `astar` and `paper` still plan pivot
            turns (plan and run warn). run and serve read it from the vehicle's SERVOn_FUNCTIONs.
        turn_radius_m (float, 0.9): the tightest circle an Ackermann vehicle drives (TURN_RADIUS).
        reverse (bool, True): an Ackermann vehicle may back up where driving forward finds no route (a
            dead end it cannot turn round in): the mission then says MAV_CMD_DO_SET_REVERSE before each
            stretch driven backward, and the vehicle stops CUSP_HOLD_S at each change of gear.
    """

    radius_m: float = 0.0
    speed_m_s: float = 2.0
    accel_m_s2: float = 1.0
    pivot_rate_deg_s: float = 60.0
    pivot_angle_deg: float = 60.0
    pivot_delay_s: float = 0.0
    wp_radius_m: float | None = None
    tracking_m: float = 0.3
    overshoot_m: float | None = 0.0
    steering: str = "skid"
    turn_radius_m: float = 0.9
    reverse: bool = True

    def stop_overshoot_m(self) -> float:
        """`overshoot_m`, or its default for `speed_m_s`."""
        if self.overshoot_m is not None:
            return self.overshoot_m
        return STOP_OVERSHOOT_M + STOP_OVERSHOOT_S * self.speed_m_s

    def acceptance_radius_m(self, resolution: float) -> float:
        """WP_RADIUS: `wp_radius_m`, or half a cell of `resolution` (the bundled simulator's default too)."""
        return self.wp_radius_m if self.wp_radius_m is not None else resolution / 2
