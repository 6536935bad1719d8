"""The planner's cost models on maps where they decide the route: travel time against the paper's
linear p(n), and the soft clearance margin."""

from __future__ import annotations

import numpy as np

from rover_planner.planning.grid import GridMap
from rover_planner.planning.planner import plan_route
from rover_planner.planning.route import turning_point_indices
from rover_planner.planning.settings import PlannerSettings, VehicleSettings
from rover_planner.planning.turn_cost import PivotModel

# An aisle 6 cells wide, closed at the east end: out to the end, then back to the west.
AISLE = np.zeros((8, 20), dtype=bool)
AISLE[0, :] = AISLE[7, :] = True
AISLE[:, 19] = True
VEHICLE = VehicleSettings(radius_m=0.3, speed_m_s=1.5, accel_m_s2=0.8, pivot_rate_deg_s=45.0, tracking_m=0.0)


def test_a_u_turn_is_one_pivot_under_the_time_cost() -> None:
    grid = GridMap(AISLE, 1.0)
    route = plan_route(grid, (1, 3), [(17, 3), (1, 3)], 90.0, PlannerSettings(), VEHICLE)
    corners = route.cells[turning_point_indices(route.cells)].tolist()
    # Out and back along the same row: a 180-degree pivot at the goal, no two-turn jog beside it.
    assert corners == [[1, 3], [17, 3], [1, 3]]
    m = PivotModel(1.5, 0.8, 45.0, 60.0, 0.0)
    expected = 32.0 + 1.5 * float(m.lost_s(180.0))
    assert abs(route.metrics.cost_m - expected) < 1e-6 and route.cost == "time"


def test_the_paper_cost_prices_a_u_turn_as_two_turns() -> None:
    grid = GridMap(AISLE, 1.0)
    route = plan_route(grid, (1, 3), [(17, 3), (1, 3)], 90.0, PlannerSettings(cost="paper", turn_cost_m=4.0), VEHICLE)
    assert abs(route.metrics.cost_m - (32.0 + 2 * 4.0)) < 1e-6 and route.cost == "paper"


def test_the_margin_keeps_routes_down_the_middle_of_an_aisle() -> None:
    grid = GridMap(AISLE, 0.5)  # 2 m of aisle between walls at rows 0 and 7
    hug = plan_route(grid, (1, 1), [(17, 1)], None, PlannerSettings(margin_cost=0.0),
                     VehicleSettings(radius_m=0.2, tracking_m=0.6))
    # Four pivots (in and out of the middle) cost 56 cells at these speeds; the margin along the wall,
    # 17 cells at up to 20 each, more.
    mid = plan_route(grid, (1, 1), [(17, 1)], None, PlannerSettings(margin_cost=20.0),
                     VehicleSettings(radius_m=0.2, tracking_m=0.6))
    assert set(hug.cells[:, 1].tolist()) == {1}  # straight along the wall: nothing says otherwise
    rows = mid.cells[:, 1]
    # Out of the wall's margin (0.2 + 0.6 m, i.e. rows 2 to 5 are clear of it) for the aisle's length.
    assert rows.max() >= 2 and (rows[3:-3] >= 2).all() and (rows <= 5).all()
    assert mid.metrics.length_m > hug.metrics.length_m  # it paid the detour in and out
