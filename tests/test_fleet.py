"""Fleet planning (planning/fleet.py): conflict-free timed routes, checked by sampling the rovers' positions
independently of how they were planned, and a fleet of one against the Dijkstra oracle."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Callable

import numpy as np
import pytest
from dijkstra_oracle import move_allowed, oracle_tour_cost
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from rover_planner.common.errors import MissionError, NoRouteError
from rover_planner.mission.schema import parse_mission
from rover_planner.planning.action_graph import action_graph, run_in_order
from rover_planner.planning.fleet import FleetMember, FleetPlan, fleet_conflicts, plan_fleet
from rover_planner.planning.planner import pivot_model
from rover_planner.planning.settings import VehicleSettings

GAP = 0.5


def assert_valid(plan: FleetPlan, blocked: np.ndarray, members: list[FleetMember], gap_m: float = GAP) -> None:
    """Every route starts on its start, moves between neighbouring free cells at no more than cruise speed,
    visits its goals in order and ends on the last; and no two rovers ever come too close."""
    for route, m in zip(plan.routes, members, strict=True):
        cells = route.cells
        assert tuple(cells[0]) == m.start and tuple(cells[-1]) == (m.goals[-1] if m.goals else m.start)
        step_s = plan.resolution / m.vehicle.speed_m_s
        for i in range(len(cells) - 1):
            (x, y), (nx, ny) = cells[i], cells[i + 1]
            assert move_allowed(blocked, int(x), int(y), int(nx - x), int(ny - y)), (route.name, i)
            assert route.arrive_s[i] <= route.leave_s[i] + 1e-9
            assert route.arrive_s[i + 1] - route.leave_s[i] >= math.hypot(nx - x, ny - y) * step_s - 1e-9
        visited = [tuple(c) for c in cells]
        at = 0
        for goal in m.goals:
            at = visited.index(goal, at)
        assert route.travel_s >= route.alone_s - 1e-9
    assert plan.sum_s >= plan.lower_bound_s - 1e-9
    assert plan.makespan_s == max(r.travel_s for r in plan.routes)
    assert fleet_conflicts(plan, gap_m) == []


def corridor_with_bay() -> np.ndarray:
    """A corridor 7 cells long, one wide, with a bay two cells deep off its middle."""
    free = np.zeros((3, 7), dtype=bool)
    free[0, :] = True
    free[1:, 3] = True
    return ~free


def test_two_rovers_swap_the_ends_of_a_corridor_by_its_bay():
    blocked = corridor_with_bay()
    members = [FleetMember("a", (0, 0), ((6, 0),)), FleetMember("b", (6, 0), ((0, 0),))]
    plan = plan_fleet(blocked, 1.0, members, gap_m=GAP)
    assert_valid(plan, blocked, members)
    # Head-on, one of them must step into the bay and let the other by.
    assert any((3, 2) in map(tuple, r.cells) for r in plan.routes)
    assert plan.restarts > 0  # priorities alone cannot do it: whoever goes first traps the other


def test_four_rovers_cross_one_intersection():
    free = np.zeros((9, 9), dtype=bool)
    free[4, :] = free[:, 4] = True
    blocked = ~free
    members = [FleetMember("west", (0, 4), ((8, 4),)), FleetMember("east", (8, 4), ((0, 4),), start_heading=270.0),
               FleetMember("south", (4, 0), ((4, 8),)), FleetMember("north", (4, 8), ((4, 0),))]
    with pytest.raises(NoRouteError):
        plan_fleet(blocked, 1.0, members, gap_m=GAP, max_nodes=50)  # crossings with no room to pass: none
    free[3:6, :] = free[:, 3:6] = True  # arms three cells wide: each rover keeps to its right
    members = [FleetMember("west", (0, 3), ((8, 3),)), FleetMember("south", (5, 0), ((5, 8),)),
               FleetMember("east", (8, 5), ((0, 5),)), FleetMember("north", (3, 8), ((3, 0),))]
    plan = plan_fleet(~free, 1.0, members, gap_m=0.2)
    assert_valid(plan, ~free, members, 0.2)
    assert plan.sum_s > plan.lower_bound_s  # they cannot all cross at once: someone gives way


def test_a_fleet_of_one_is_timed_as_the_single_rover_search_prices_it():
    blocked = np.zeros((6, 6), dtype=bool)
    blocked[1:5, 2] = True
    vehicle = VehicleSettings(speed_m_s=1.5, accel_m_s2=0.8, pivot_rate_deg_s=45.0)
    member = FleetMember("solo", (0, 0), ((5, 5), (3, 0)), start_heading=90.0, vehicle=vehicle)
    plan = plan_fleet(blocked, 0.25, [member])
    model = pivot_model(vehicle)
    per_s = vehicle.speed_m_s / 0.25
    cells = oracle_tour_cost(blocked, (0, 0), [(5, 5), (3, 0)], 4, lambda d: per_s * float(model.lost_s(d)), 90.0,
                             lambda d: per_s * float(model.start_s(d)))
    assert cells is not None
    assert plan.routes[0].travel_s == pytest.approx(cells / per_s)
    assert plan.routes[0].travel_s == plan.lower_bound_s and plan.routes[0].waits_s == 0.0


@st.composite
def fleets(draw: st.DrawFn) -> tuple[np.ndarray, list[FleetMember], int]:
    size = draw(st.integers(5, 8))
    blocked = np.array(draw(st.lists(st.booleans(), min_size=size * size, max_size=size * size)),
                       dtype=bool).reshape(size, size) & (draw(st.integers(0, 3)) > 0)
    free = [(x, y) for y in range(size) for x in range(size) if not blocked[y, x]]
    n = draw(st.integers(2, 4))
    assume(len(free) >= 2 * n)
    starts = draw(st.lists(st.sampled_from(free), min_size=n, max_size=n, unique=True))
    ends = draw(st.lists(st.sampled_from(free), min_size=n, max_size=n, unique=True))
    members = [FleetMember(f"r{i}", s, (e,), start_heading=draw(st.sampled_from([None, 0.0, 90.0])))
               for i, (s, e) in enumerate(zip(starts, ends, strict=True))]
    return blocked, members, draw(st.sampled_from([4, 8]))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(fleets())
def test_any_plan_keeps_the_rovers_apart(problem):
    blocked, members, connectivity = problem
    try:
        plan = plan_fleet(blocked, 1.0, members, connectivity=connectivity, gap_m=GAP, max_nodes=200)
    except NoRouteError:
        assume(False)  # walled in, or no way found within the bounds: nothing to check
        return
    assert_valid(plan, blocked, members)
    again = plan_fleet(blocked, 1.0, members, connectivity=connectivity, gap_m=GAP, max_nodes=200)
    assert [r.cells.tolist() for r in again.routes] == [r.cells.tolist() for r in plan.routes]
    assert [r.arrive_s.tolist() for r in again.routes] == [r.arrive_s.tolist() for r in plan.routes]


@pytest.mark.parametrize(("members", "message"), [
    ([FleetMember("a", (0, 0), ((3, 0),)), FleetMember("b", (0, 0), ((1, 0),))],
     "b: starts on the same cell as a, [0, 0]"),
    ([FleetMember("a", (0, 0), ((3, 0),)), FleetMember("b", (1, 0), ((3, 0),))],
     "b: ends on the same cell as a, [3, 0]"),
    ([FleetMember("a", (0, 0), ((3, 0),)), FleetMember("b", (0, 1), ((3, 1),))],
     "b: its end [3, 1] is 1.00 m from a's, [3, 0]: two rovers cannot both stay there (they need 1.30 m)"),
    ([FleetMember("a", (0, 0), ((2, 1),))], "a: goal [2, 1] is inside an obstacle (or off the map)"),
    ([FleetMember("a", (0, 0), ((9, 0),))], "a: goal [9, 0] is inside an obstacle (or off the map)"),
])
def test_a_fleet_that_cannot_be_planned_names_the_rover(members, message):
    blocked = np.zeros((2, 4), dtype=bool)
    blocked[1, 2] = True
    with pytest.raises(NoRouteError) as e:
        plan_fleet(blocked, 1.0, members)
    assert str(e.value) == message


FLEET_MAP = '''origin: {lat: 52.0, lon: 4.37}
map: {ascii: "......\\n.####.\\n......", resolution: 1.0}
vehicle: {speed_m_s: 1.0}
'''


@pytest.mark.parametrize(("vehicles", "message"), [
    ("- {name: a, start: [0, 0], goal: [5, 2]}\n- {name: b, start: [0, 0], goal: [0, 2]}",
     "vehicles[1].start = [0, 0]: the same as vehicles[0] (a)'s"),
    ("- {name: a, start: [0, 0], goal: [5, 2]}\n- {name: b, sysid: 1, start: [1, 0], goal: [0, 2]}",
     "vehicles[1].sysid = 1: the same as vehicles[0] (a)'s"),
    ("- {name: a, start: [0, 0], goal: [5, 2]}\n- {name: a, start: [1, 0], goal: [0, 2]}",
     "vehicles[1].name = 'a': the same as vehicles[0] (a)'s"),
    ("- {name: a, start: [0, 0], goal: [5, 2]}\n- {name: b, start: [1, 1], goal: [0, 2]}",
     "vehicles[1].start = [1, 1]: inside an obstacle"),
    ("- {name: a, start: [0, 0], goals: [[5, 2], [9, 9]]}", "vehicles[0].goals[1] = [9, 9]: outside the 6x3 map"),
    ("- {name: a, start: [0, 0], goal: [5, 2], sysid: 300}", "vehicles[0].sysid = 300: must be between 1 and 255"),
    ("- {name: a, start: [0, 0], goal: [5, 2], vehicle: {radius_m: -1}}",
     "vehicles[0].vehicle.radius_m = -1: must be >= 0"),
    ("[]", "vehicles = []: must be a non-empty list of rovers"),
])
def test_fleet_mission_errors_name_the_rover(vehicles, message):
    text = FLEET_MAP + "vehicles:\n" + "\n".join("  " + line for line in vehicles.splitlines())
    with pytest.raises(MissionError) as e:
        parse_mission(text if vehicles != "[]" else FLEET_MAP + "vehicles: []", "fleet.yaml")
    assert str(e.value) == f"fleet.yaml: {message}"


def test_a_fleet_mission_gives_each_rover_its_own_settings_over_the_missions():
    m = parse_mission(FLEET_MAP + "vehicles:\n  - {start: [0, 0], goal: [5, 2]}\n"
                      "  - {start: [5, 2], goal: [0, 0], start_heading: 450, vehicle: {speed_m_s: 2.0}}", "f.yaml")
    assert [(v.name, v.sysid, v.start_heading, v.vehicle.speed_m_s) for v in m.fleet] == [
        ("rover1", 1, None, 1.0), ("rover2", 2, 90.0, 2.0)]
    assert (m.start, m.goals) == ((0, 0), [(5, 2)])  # the first rover's, for what reads one
    single = parse_mission(FLEET_MAP + "start: [0, 0]\ngoal: [5, 2]", "one.yaml")
    assert single.fleet == []


def test_plan_prints_a_fleet_and_what_cannot_take_one_refuses_it_in_one_line(tmp_path):
    from conftest import MISSIONS

    path = MISSIONS / "corridor_swap.yaml"
    done = subprocess.run([sys.executable, "-m", "rover_planner", "plan", str(path), "--json"], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert [r["name"] for r in out["rovers"]] == ["west", "east"]
    assert out["sum_s"] > out["lower_bound_s"] > 0 and out["method"] == "conflict-based"
    assert all(r["leave_s"][-1] is None and r["cells"][0] == r["start"] for r in out["rovers"])
    png = tmp_path / "fleet.png"
    done = subprocess.run([sys.executable, "-m", "rover_planner", "plan", str(path), "--png", str(png)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and png.read_bytes()[:4] == b"\x89PNG", done.stderr
    assert "west" in done.stdout and f"wrote image: {png}" in done.stdout
    for args, says in ((["run", str(path), "--connect", "udpout:127.0.0.1:9"], "one per rover"),
                       (["plan", str(path), "--out", str(tmp_path / "x.waypoints")], "fleet")):
        done = subprocess.run([sys.executable, "-m", "rover_planner", *args], capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
        assert says in done.stderr and "Traceback" not in done.stderr


def held_apart(plan: FleetPlan, gap_m: float) -> Callable[[list[int], list[bool]], None]:
    """A watch for run_in_order: no two rovers ever hold cells (the one reached, and the next while moving)
    closer than their conflict distance, however fast or slow each goes."""
    reach = max(float(np.hypot(*np.diff(r.cells, axis=0).T).max(initial=1.0)) for r in plan.routes)

    def watch(at: list[int], moving: list[bool]) -> None:
        held = [plan.routes[r].cells[at[r]:at[r] + 1 + moving[r]] for r in range(len(at))]
        for a in range(len(at)):
            for b in range(a + 1, len(at)):
                apart = (plan.radii_m[a] + plan.radii_m[b] + gap_m) / plan.resolution + reach
                d = np.hypot(*(held[a][:, None, :] - held[b][None, :, :]).transpose(2, 0, 1)).min()
                assert d >= apart - 1e-9, (plan.routes[a].name, plan.routes[b].name, at, moving)

    return watch


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(fleets(), st.integers(0, 2**16))
def test_executed_in_order_at_any_pace_the_rovers_stay_apart_and_all_arrive(problem, seed):
    blocked, members, connectivity = problem
    try:
        plan = plan_fleet(blocked, 1.0, members, connectivity=connectivity, gap_m=GAP, max_nodes=200)
    except NoRouteError:
        assume(False)
        return
    graph = action_graph(plan, GAP)
    lengths = [len(r.cells) for r in plan.routes]
    assert run_in_order(graph, lengths, seed, held_apart(plan, GAP)) == lengths


def test_the_corridor_swap_in_order_one_rover_waits_for_the_other():
    blocked = corridor_with_bay()
    plan = plan_fleet(blocked, 1.0, [FleetMember("a", (0, 0), ((6, 0),)), FleetMember("b", (6, 0), ((0, 0),))],
                      gap_m=GAP)
    graph = action_graph(plan, GAP)
    assert graph.edges > 0
    for seed in range(20):
        lengths = [len(r.cells) for r in plan.routes]
        assert run_in_order(graph, lengths, seed, held_apart(plan, GAP)) == lengths


@pytest.mark.parametrize("name", ["corridor_swap", "warehouse_fleet4", "warehouse_fleet10"])
def test_the_bundled_fleets_plan_apart(name):
    from conftest import MISSIONS

    from rover_planner.mission.plan import plan_fleet_mission
    from rover_planner.mission.schema import load_mission

    mission = load_mission(MISSIONS / f"{name}.yaml")
    fleet = plan_fleet_mission(mission)
    members = [FleetMember(v.name, v.start, tuple(v.goals), v.start_heading, v.vehicle) for v in mission.fleet]
    assert_valid(fleet, mission.grid.blocked, members, 0.3)


def test_a_fleet_mission_may_take_another_missions_map_and_world(tmp_path):
    from conftest import MISSIONS

    from rover_planner.mission.schema import load_mission

    warehouse = load_mission(MISSIONS / "warehouse.yaml")
    fleet = load_mission(MISSIONS / "warehouse_fleet4.yaml")
    assert (fleet.grid.blocked == warehouse.grid.blocked).all()
    assert (fleet.world.blocked == warehouse.world.blocked).all()
    assert (MISSIONS / "warehouse.yaml").resolve() in fleet.files
    head = "origin: {lat: 52.0, lon: 4.37}\nvehicles: [{start: [2, 2], goal: [3, 3]}]\n"
    nested = tmp_path / "nested.yaml"
    nested.write_text(head + f"map: {{mission: {MISSIONS / 'warehouse_fleet4.yaml'}}}\n")
    for body, reason in [
        ("map: {mission: nowhere.yaml}", "file not found"),
        (f"map: {{mission: {MISSIONS / 'warehouse.yaml'}, resolution: 1.0}}",
         "takes the other mission's map whole: give no other map field beside it"),
        (f"map: {{mission: {nested}}}", "names a mission whose map is another's: name that one"),
    ]:
        with pytest.raises(MissionError) as e:
            parse_mission(head + body, "f.yaml", tmp_path)
        assert str(e.value).startswith("f.yaml: map.mission = ") and reason in str(e.value), str(e.value)
