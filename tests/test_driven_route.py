"""The route as the vehicle drives it: exact clearance of swept shapes, and waypoints the stub drives clear."""

from __future__ import annotations

import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from sitl_harness import load, run_until

from rover_planner.common.errors import NoRouteError
from rover_planner.mission.schema import Mission, load_mission
from rover_planner.planning.amended_astar import AmendedAStar
from rover_planner.planning.clearance import clearance
from rover_planner.planning.driven_route import DriveModel, drivable_marks
from rover_planner.planning.grid import GridMap
from rover_planner.planning.planner import plan_route, planning_grid, resolve_turn_cost_m, turn_costs
from rover_planner.planning.route import turning_point_indices
from rover_planner.planning.settings import PlannerSettings, VehicleSettings
from sitl_stub.link import Link
from sitl_stub.sim import AUTO, HOLD, Simulator

WAREHOUSE = Path(__file__).resolve().parent.parent / "missions" / "warehouse.yaml"

coord = st.floats(0.0, 8.0, allow_nan=False)


@given(st.lists(st.tuples(coord, coord), min_size=2, max_size=3),
       st.lists(st.tuples(st.integers(0, 7), st.integers(0, 7)), min_size=1, max_size=6))
def test_clearance_is_the_nearest_distance_of_the_shape(vertices, obstacles):
    shape = np.array(vertices)
    blocked = np.zeros((8, 8), dtype=bool)
    for x, y in obstacles:
        blocked[y, x] = True
    exact = clearance(shape, blocked, 1.0, 20.0)
    sampled, spacing = sampled_clearance(shape, blocked, 1.0)
    assert exact <= sampled + 1e-9
    assert sampled - exact <= spacing + 1e-9


def sampled_clearance(shape: np.ndarray, blocked: np.ndarray, res: float) -> tuple[float, float]:
    """The oracle: the nearest obstacle square to dense samples of the shape (its edges and, for a
    triangle, its inside), and the sample spacing that bounds its error."""
    a, b = np.meshgrid(np.linspace(0, 1, 81), np.linspace(0, 1, 81))
    keep = a + b <= 1.0 if len(shape) == 3 else b == 0
    c = shape[-1] if len(shape) == 3 else shape[0]
    samples = shape[0] + a[keep, None] * (shape[1] - shape[0]) + b[keep, None] * (c - shape[0])
    squares = np.argwhere(blocked)[:, ::-1].astype(float) * res
    gap = np.maximum(np.maximum(squares[None] - samples[:, None], samples[:, None] - squares[None] - res), 0.0)
    spacing = max(np.hypot(*(shape[1] - shape[0])), np.hypot(*(c - shape[0]))) / 80
    return float(np.hypot(gap[..., 0], gap[..., 1]).min()), spacing


def drive_in_stub(mission: Mission, cells: np.ndarray, marks: np.ndarray) -> tuple[int, bool]:
    """Upload the centres of cells[marks[1:]] to the stub in-process, drive them in AUTO until it completes
    the mission (ArduPilot's "Mission Complete", still in AUTO) or holds after a collision:
    its collisions, and whether it completed the mission."""
    link = Link("udpin:127.0.0.1:0")
    try:
        # Booted already; a collision reported and held (the stub's own report), so that the drive ends there.
        sim = Simulator(mission, link, speedup=float("inf"), boot_s=0.0, ready_s=0.0, report_collisions=True)
        points = (cells[marks[1:]] + 0.5) * mission.grid.resolution
        load(sim, [(16, 0.0, 0.0, e, n) for e, n in points])
        sim.arm(True, False)
        sim.set_mode(AUTO)
        run_until(sim, lambda: sim.mode == HOLD or sim.mission_complete, limit_s=200.0)
        return sim.collisions, sim.mission_complete
    finally:
        link.close()


def test_a_jog_shorter_than_wp_radius_is_driven_clear_by_the_stub():
    """The soak's collision: south past a pillar, the turning points jog one cell (0.25 m = WP_RADIUS);
    the stub counts the jog reached at once and cuts from its start to the next turn into the pillar."""
    mission = load_mission(str(WAREHOUSE))
    # The paper's cost and no tracking margin: the route the soak planned, hugging the pillar.
    mission = replace(mission, world=mission.grid, start=(89, 113), start_heading=180.0, goals=[(92, 74)],
                      planner=replace(mission.planner, cost="paper"), vehicle=replace(mission.vehicle, tracking_m=0.0))
    plan = plan_route(mission.grid, mission.start, mission.goals, mission.start_heading, mission.planner,
                      mission.vehicle)
    corners = turning_point_indices(plan.cells)
    legs = np.hypot(*np.diff(plan.cells[corners], axis=0).T) * mission.grid.resolution
    assert legs.min() <= mission.vehicle.wp_radius_m  # the jog is there
    assert (plan.drive.repaired, plan.drive.faults) == (1, 0)

    assert drive_in_stub(mission, plan.cells, corners) == (1, False)  # the turning points: into the pillar
    assert drive_in_stub(mission, plan.cells, plan.marks) == (0, True)


@given(st.lists(st.tuples(st.integers(0, 13), st.integers(0, 13)), max_size=30),
       st.sampled_from([4, 8]), st.sampled_from([0.5, 1.0, 1.5]))
def test_every_leg_is_longer_than_wp_radius_and_goals_stay(obstacles, connectivity, wp_radius_cells):
    blocked = np.zeros((14, 14), dtype=bool)
    for x, y in obstacles:
        blocked[y, x] = True
    start, goals = (0, 0), [(13, 13), (0, 13)]
    for x, y in (start, *goals):
        blocked[y, x] = False
    res = 0.5
    vehicle = VehicleSettings(radius_m=0.2, wp_radius_m=wp_radius_cells * res)
    try:
        plan = plan_route(GridMap(blocked, res), start, goals, 0.0, PlannerSettings(connectivity=connectivity),
                          vehicle)
    except NoRouteError:
        return
    points = (plan.cells[plan.marks] + 0.5) * res
    on_route = [tuple(c) for c in plan.cells[plan.marks].tolist()]
    assert np.all(np.diff(plan.marks) > 0)
    assert all(g in on_route for g in goals) and on_route[-1] == goals[-1]
    if plan.drive.faults:
        return
    # Nothing reported: every leg but one ending the route within WP_RADIUS is long enough to be driven,
    # and each clears the obstacles by the radius (by the sampling oracle, within its spacing).
    legs = np.hypot(*np.diff(points, axis=0).T)
    wp_radius = DriveModel.of(vehicle, res).wp_radius_m
    assert (legs[:-1] > wp_radius).all()
    for a, b in itertools.pairwise(points):
        if blocked.any() and np.hypot(*(b - a)) > wp_radius:  # (a last leg inside WP_RADIUS is not driven)
            sampled, spacing = sampled_clearance(np.array([a, b]), blocked, res)
            assert sampled >= vehicle.radius_m - spacing - 1e-9


def test_plain_turning_points_when_nothing_is_cut():
    """Half-cell WP_RADIUS, pivots at every 90-degree turn: the paper's turning points are what is driven."""
    blocked = np.zeros((10, 10), dtype=bool)
    blocked[2:8, 4] = True
    plan = plan_route(GridMap(blocked, 1.0), (0, 5), [(9, 5)], 90.0, PlannerSettings(), VehicleSettings(0.4))
    assert plan.marks.tolist() == turning_point_indices(plan.cells).tolist()
    assert (plan.drive.repaired, plan.drive.faults) == (0, 0)


def test_a_stretch_no_waypoints_drive_clear_is_searched_again():
    """Beside the warehouse pillar at (86, 58), the searched route's jog cannot be driven clear by any
    choice of its own cells; the planner closes that stretch, searches again, and the stub drives it."""
    mission = load_mission(str(WAREHOUSE))
    start, goal = (88, 55), (70, 57)
    mission = replace(mission, world=mission.grid, start=start, start_heading=0.0, goals=[goal])
    res, vehicle = mission.grid.resolution, mission.vehicle
    turn_cells = resolve_turn_cost_m(mission.planner, vehicle) / res
    first, _ = AmendedAStar(planning_grid(mission.grid, vehicle.radius_m), 4, turn_cells).plan_tour(start, [goal], 0.0)
    as_searched = drivable_marks(first.cells, turning_point_indices(first.cells), np.array([len(first.cells) - 1]),
                                 mission.grid.blocked, res, DriveModel.of(vehicle, res))
    assert as_searched.faults > 0 and as_searched.intrusion_m > 0.05
    plan = plan_route(mission.grid, start, [goal], 0.0, mission.planner, vehicle)
    assert plan.drive.faults == 0
    assert drive_in_stub(mission, plan.cells, plan.marks) == (0, True)


def test_a_pivot_carried_into_a_pillar_is_searched_again():
    """West along a bay-2 aisle, then north up the cross aisle past the pillar at (86, 58): for an ArduPilot
    rover (vehicle.overshoot_m auto) that pivots into the cross aisle, comes to rest past the corner and
    carries that west into the pillar, no choice of the route's own cells drives clear. The planner closes
    that stretch, searches again, and the new route drives clear in the model and in the stub."""
    mission = load_mission(str(WAREHOUSE))
    start, goal, heading = (120, 42), (89, 62), 270.0
    mission = replace(mission, world=mission.grid, start=start, start_heading=heading, goals=[goal],
                      vehicle=replace(mission.vehicle, overshoot_m=None))  # ArduPilot's
    res, vehicle = mission.grid.resolution, mission.vehicle
    turns = turn_costs(mission.planner, vehicle, res)
    first, _ = AmendedAStar(planning_grid(mission.grid, vehicle.radius_m), 4, turns).plan_tour(start, [goal], heading)
    as_searched = drivable_marks(first.cells, turning_point_indices(first.cells), np.array([len(first.cells) - 1]),
                                 mission.grid.blocked, res, DriveModel.of(vehicle, res))
    assert as_searched.faults > 0 and as_searched.intrusion_m > 0.05
    plan = plan_route(mission.grid, start, [goal], heading, mission.planner, vehicle)
    assert plan.drive.faults == 0
    assert drive_in_stub(mission, plan.cells, plan.marks) == (0, True)


def test_a_pivots_overshoot_is_carried_past_the_next_waypoint():
    """North after a pivot at (3, 0), a block 0.1 m beyond the route's clearance east of it 5 m on: a
    rover that overshoots its pivots by 0.4 m carries that east for PIVOT_CARRY_M, past a waypoint on the
    way; one that stops on the waypoint passes clear."""
    cells = np.array([[x, 0] for x in range(4)] + [[3, y] for y in range(1, 9)])
    blocked = np.zeros((10, 6), dtype=bool)
    blocked[5, 4] = True  # 0.5 m from the route's centre line: clear by 0.2 m of a 0.3 m radius
    blocked[1:, :3] = True  # a wall west and north of the first leg: no corner of the route can be cut
    goal = np.array([len(cells) - 1])

    def faults(marks: list[int], overshoot_m: float) -> tuple[int, float]:
        model = DriveModel(radius_m=0.3, wp_radius_m=0.5, pivot_angle_deg=60.0, rejoin_m=1.0, overshoot_m=overshoot_m)
        walk = drivable_marks(cells, np.array(marks), goal, blocked, 1.0, model)
        return walk.faults, round(float(walk.intrusion_m), 3)

    assert faults([0, 3, 11], 0.0) == (0, 0.0)
    assert faults([0, 3, 11], 0.4) == (1, 0.2)
    assert faults([0, 3, 5, 11], 0.4) == (1, 0.2)  # a waypoint on the straight line: still carried


def test_the_overshoot_is_the_missions_or_ardupilots_at_its_speed(tmp_path):
    text = WAREHOUSE.read_text()
    assert "overshoot_m" not in text  # the bundled mission leaves it to the default: the simulator's
    vehicle = load_mission(str(WAREHOUSE)).vehicle
    assert DriveModel.of(vehicle, 0.25).overshoot_m == 0.0
    for value, expected in (("auto", 0.25 + 0.085 * vehicle.speed_m_s), ("0.1", 0.1), ("0", 0.0)):
        path = tmp_path / f"w-{value}.yaml"
        path.write_text(text.replace("vehicle: {", f"vehicle: {{overshoot_m: {value}, "))
        assert DriveModel.of(load_mission(str(path)).vehicle, 0.25).overshoot_m == pytest.approx(expected)
