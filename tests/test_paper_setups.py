"""The paper's three setups and the bundled realistic missions: routes found, fewer turns."""

from __future__ import annotations

import itertools

import pytest
from conftest import MISSIONS
from dijkstra_oracle import move_allowed

from rover_planner.common.errors import PaperMethodStuck
from rover_planner.mission.plan import plan_mission
from rover_planner.mission.schema import load_mission
from rover_planner.planning.planner import planning_grid

ALL = ["paper_setup1", "paper_setup2", "paper_setup3", "warehouse", "outdoor_site"]


@pytest.mark.parametrize("name", ALL)
def test_amended_has_no_more_turns_than_astar(name: str) -> None:
    mission = load_mission(MISSIONS / f"{name}.yaml")
    amended = plan_mission(mission, "amended")
    astar = plan_mission(mission, "astar")
    assert amended.metrics.turns <= astar.metrics.turns
    assert amended.metrics.cost_m <= astar.metrics.cost_m + 1e-9
    blocked = planning_grid(mission.grid, mission.vehicle.radius_m)
    for plan in (amended, astar):
        assert tuple(plan.cells[0]) == mission.start and tuple(plan.cells[-1]) == mission.goals[-1]
        for (x0, y0), (x1, y1) in zip(plan.cells[:-1], plan.cells[1:], strict=True):
            assert move_allowed(blocked, int(x0), int(y0), int(x1 - x0), int(y1 - y0))
        visited = {tuple(c) for c in plan.cells.tolist()}
        assert set(mission.goals) <= visited


def test_paper_setup1_turn_minimised() -> None:
    plan = plan_mission(load_mission(MISSIONS / "paper_setup1.yaml"))
    assert (plan.metrics.length_m, plan.metrics.turns) == (13.0, 1)
    assert [(w.x, w.y) for w in plan.waypoints] == [(0, 0), (0, 6), (7, 6)]


def test_paper_literal_method_on_the_setups() -> None:
    # Setups 1 and 3 succeed with the quadrant rule; setup 2's L-shaped obstacle traps it.
    for n in (1, 3):
        mission = load_mission(MISSIONS / f"paper_setup{n}.yaml")
        paper = plan_mission(mission, "paper")
        assert paper.metrics.cost_m >= plan_mission(mission, "amended").metrics.cost_m - 1e-9
    with pytest.raises(PaperMethodStuck, match="dead-ended"):
        plan_mission(load_mission(MISSIONS / "paper_setup2.yaml"), "paper")


def test_world_holds_obstacles_the_planner_does_not_know() -> None:
    mission = load_mission(MISSIONS / "warehouse.yaml")
    hidden = mission.world.blocked & ~mission.grid.blocked
    assert hidden.sum() == 8 * 7 + 9 * 7
    assert (mission.world.blocked >= mission.grid.blocked).all()


def test_waypoints_are_turning_points_and_goals() -> None:
    mission = load_mission(MISSIONS / "warehouse.yaml")
    plan = plan_mission(mission)
    xy = [(w.x, w.y) for w in plan.waypoints]
    assert set(mission.goals) <= set(xy) and xy[0] == mission.start
    # Every heading change is at a waypoint, so between waypoints the rover drives straight.
    assert len(xy) <= plan.metrics.turns + len(mission.goals) + 1
    for a, b in itertools.pairwise(xy):
        assert (a[0] == b[0]) != (a[1] == b[1]), f"{a} -> {b} is not one straight 4-connected leg"
