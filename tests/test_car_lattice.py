"""The car lattice: its primitives, exactness against a brute-force Dijkstra over (cell, heading), and the
warehouse planned and driven for a car (the stub's Ackermann frame)."""

from __future__ import annotations

import itertools
import json
import math
import re
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from conftest import MISSIONS
from dijkstra_oracle import oracle_lattice_tour_cost
from hypothesis import given
from hypothesis import strategies as st
from mcap.reader import make_reader
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_harness import simulator_thread

from rover_planner.mission.schema import load_mission
from rover_planner.operations.sitl_process import free_udp_port
from rover_planner.planning.car_lattice import (
    REVERSE_PENALTY,
    CarLattice,
    Primitive,
    car_primitives,
    heading_index,
    primitive_ends,
    reversed_legs,
    reversing_primitives,
    route_marks,
)
from rover_planner.planning.moves import angle_between, compass_of_move
from rover_planner.planning.planner import plan_route, planning_grid

RADII = [0.5, 1.0, 2.0, 3.6, 5.0]


@pytest.mark.parametrize("radius", RADII)
def test_primitives_are_drivable_and_symmetric(radius):
    table = car_primitives(radius)
    assert len(table) == 40
    for i, p in enumerate(table):
        assert p.start == i // 5 and (p.end - p.start) % 8 == p.turn % 8
        # No shorter than the way it goes (the Euclidean heuristic's admissibility), arcs no tighter than asked.
        assert p.length >= math.hypot(p.dx, p.dy) - 1e-12
        assert p.turn == 0 or p.radius >= radius - 1e-9
        cells = np.vstack([[0, 0], p.swept])
        assert np.abs(np.diff(cells, axis=0)).max() == 1 and tuple(cells[-1]) == (p.dx, p.dy)
        assert len({*map(tuple, cells.tolist())}) == len(cells)
        assert {*map(tuple, p.swept.tolist())} <= {*map(tuple, p.clear.tolist())}
    # Turned by 90 degrees, heading k's primitives are heading k + 2's, exactly.
    for a, b in zip(table, table[10:] + table[:10], strict=True):
        assert (b.dx, b.dy) == (a.dy, -a.dx) and b.turn == a.turn and b.length == a.length
        assert b.swept.tolist() == [[y, -x] for x, y in a.swept.tolist()]


@pytest.mark.parametrize("radius", RADII)
def test_reversing_primitives_are_the_forward_ones_driven_tail_first(radius):
    forward, table = car_primitives(radius), reversing_primitives(radius)
    assert table[:40] == forward and len(table) == 160
    backward = {(p.start % 8, p.end % 8, p.dx, p.dy): p for p in table if p.reverse}
    for p in forward:
        b = backward[(p.end, p.start, -p.dx, -p.dy)]
        # The same centre line the other way: its cells in reverse order, the same ones needed free.
        path = np.vstack([[0, 0], p.swept])
        assert b.swept.tolist() == (path[::-1][1:] - [p.dx, p.dy]).tolist()
        needed = {*map(tuple, (np.vstack([[0, 0], p.clear]) - [p.dx, p.dy]).tolist())} - {(0, 0)}
        assert {*map(tuple, b.clear.tolist())} == needed
        assert (b.length, b.radius, b.turn) == (p.length, p.radius, -p.turn)
        if p.via >= 0:
            assert (b.swept[b.via] + [p.dx, p.dy]).tolist() == p.swept[p.via].tolist()  # the same cell
    for p in table:  # lattice headings: + 8 in reverse gear; a cusp exactly where the gear changes
        assert (p.end >= 8) == p.reverse and p.cusp == ((p.start >= 8) != p.reverse)
    # Every lattice heading leaves by 5 moves in each gear, and is arrived at by 10 (parent codes fit a nibble).
    assert all(sum(p.start == k for p in table) == 10 and sum(p.end == k for p in table) == 10 for k in range(16))


@st.composite
def car_problems(draw: st.DrawFn) -> tuple[np.ndarray, tuple[int, int], list[tuple[int, int]]]:
    w = draw(st.integers(2, 11))
    h = draw(st.integers(2, 11))
    density = draw(st.sampled_from([0.0, 0.1, 0.2, 0.35]))
    blocked = np.random.default_rng(draw(st.integers(0, 2**31 - 1))).random((h, w)) < density
    cells = st.tuples(st.integers(0, w - 1), st.integers(0, h - 1))
    start = draw(cells)
    goals = draw(st.lists(cells, min_size=1, max_size=3))
    for x, y in [start, *goals]:
        blocked[y, x] = False
    return blocked, start, goals


def assert_drivable(blocked: np.ndarray, table: tuple[Primitive, ...], result, start, goals, start_heading) -> float:
    """The route is primitives chained heading to heading, from the start heading, every cell they need free,
    its dense cells their swept cells, visiting the goals in order at primitive ends; returns its cost."""
    h, w = blocked.shape
    prims = [table[p] for p in result.primitives.tolist()]
    if start_heading is not None and prims:
        assert prims[0].start == heading_index(start_heading)  # no turning on the spot at the start
    here = np.array(start)
    cells = [here]
    ends = [tuple(start)]
    for a, b in itertools.pairwise(prims):
        assert b.start == a.end  # no turning on the spot anywhere
    for p in prims:
        for x, y in (here + p.clear).tolist():
            assert 0 <= x < w and 0 <= y < h and not blocked[y, x], "a primitive crosses a blocked cell"
        cells += list(here + p.swept)
        here = here + np.array([p.dx, p.dy])
        ends.append(tuple(here.tolist()))
    assert np.array_equal(np.array(cells), result.cells)
    assert np.array_equal(primitive_ends(result.primitives, table), np.arange(len(cells))[
        np.cumsum([0] + [len(p.swept) for p in prims])[1:]])
    i = 0
    for end in ends:
        while i < len(goals) and end == goals[i]:
            i += 1
    assert i == len(goals), "the goals are reached in order, each where a primitive ends"
    return sum(p.length for p in prims)


@given(car_problems(), st.sampled_from(RADII[:4]), st.sampled_from([0.0, 0.004, 1.5]),
       st.one_of(st.none(), st.sampled_from([0.0, 90.0, 200.0, 22.5, 315.0])), st.booleans(), st.integers(0, 2**31 - 1))
def test_car_lattice_matches_oracle(problem, radius, change_cost, start_heading, costly, seed):
    blocked, start, goals = problem
    cell_cost = np.random.default_rng(seed).choice([0.0, 0.5, 3.0], size=blocked.shape) if costly else None
    table = car_primitives(radius)
    expected = oracle_lattice_tour_cost(blocked, start, goals, table, start_heading, change_cost, cell_cost)
    car = CarLattice(blocked, radius, change_cost, cell_cost=cell_cost)
    bounded, _ = car.plan_tour(start, goals, start_heading)  # arrivals up to a loop dearer than the best
    result, reached = car.plan_tour(start, goals, start_heading, arrival_bound=math.inf)  # exact
    if expected is None:
        assert result is None and reached < len(goals)
        return
    assert result is not None and reached == len(goals)
    assert math.isclose(result.cost, expected, rel_tol=1e-9, abs_tol=1e-9)
    assert bounded is not None and bounded.cost >= expected - 1e-9
    assert_drivable(blocked, table, bounded, start, goals, start_heading)
    length = assert_drivable(blocked, table, result, start, goals, start_heading)
    turns = sum(abs(table[p].turn) for p in result.primitives.tolist())
    margin = 0.0 if cell_cost is None else float(sum(cell_cost[y, x] for x, y in result.cells[1:].tolist()))
    assert math.isclose(result.cost, length + change_cost * turns + margin, rel_tol=1e-9, abs_tol=1e-9)
    if len(goals) == 1:
        single = car.plan(start, goals[0], start_heading)
        assert single is not None and math.isclose(single.cost, expected, rel_tol=1e-9, abs_tol=1e-9)


@given(car_problems(), st.sampled_from(RADII[:3]), st.sampled_from([0.0, 0.004, 1.5]),
       st.sampled_from([0.0, 2.5, 12.0]), st.one_of(st.none(), st.sampled_from([0.0, 90.0, 200.0])),
       st.integers(0, 2**31 - 1))
def test_reversing_car_lattice_matches_oracle(problem, radius, change_cost, cusp_cost, start_heading, seed):
    blocked, start, goals = problem
    cell_cost = np.random.default_rng(seed).choice([0.0, 0.5, 3.0], size=blocked.shape)
    table = reversing_primitives(radius)
    expected = oracle_lattice_tour_cost(blocked, start, goals, table, start_heading, change_cost, cell_cost,
                                        cusp_cost, REVERSE_PENALTY)
    car = CarLattice(blocked, radius, change_cost, cell_cost=cell_cost, cusp_cost=cusp_cost)
    result, reached = car.plan_tour(start, goals, start_heading, arrival_bound=math.inf)
    if expected is None:
        assert result is None and reached < len(goals)
        return
    assert result is not None and reached == len(goals)
    assert math.isclose(result.cost, expected, rel_tol=1e-9, abs_tol=1e-9)
    prims = [table[p] for p in result.primitives.tolist()]
    if start_heading is not None and prims:
        assert prims[0].start % 8 == heading_index(start_heading)
    assert all(b.start == a.end for a, b in itertools.pairwise(prims))  # gear and heading carried on


def test_a_car_facing_a_dead_end_backs_out_and_says_where():
    # A lane 3 cells wide, closed to the north; the car faces the closed end, its goal behind it, and cannot
    # turn round in the lane: forward only there is no route, backing up it reverses out, then drives on.
    blocked = np.ones((14, 9), dtype=bool)
    blocked[2:13, 3:6] = False  # the lane, x 3..5, y 2..12
    blocked[0:3, :] = False  # open ground south of it
    start, goal = (4, 11), (1, 1)
    assert CarLattice(blocked, 1.0, 0.004).plan(start, goal, 0.0) is None
    car = CarLattice(blocked, 1.0, 0.004, cusp_cost=5.0)
    result = car.plan(start, goal, 0.0)
    assert result is not None
    prims = [car.primitives[p] for p in result.primitives.tolist()]
    assert prims[0].reverse and not prims[-1].reverse and sum(p.cusp for p in prims) == 1
    marks = np.union1d([0, len(result.cells) - 1], route_marks(result.primitives, car.primitives))
    legs = reversed_legs(marks, result.primitives, car.primitives)
    cusp = int(np.flatnonzero(np.diff(legs.astype(int)))[0])  # the leg after which the gear changes
    assert legs[: cusp + 1].all() and not legs[cusp + 1 :].any()
    assert primitive_ends(result.primitives, car.primitives)[sum(1 for p in prims if p.reverse) - 1] == marks[cusp + 1]


def test_a_car_route_back_through_its_start_cell_is_exact():
    # The start is a state of the lattice: a car leaves it by any primitive of its heading, so a later pass
    # through the start cell (here on to the second goal, behind the car) is searched like any other.
    blocked = np.zeros((9, 9), dtype=bool)
    start, goals, table = (2, 4), [(2, 5), (2, 3)], car_primitives(1.0)
    result, reached = CarLattice(blocked, 1.0, 0.004).plan_tour(start, goals, 0.0, arrival_bound=math.inf)
    assert result is not None and reached == len(goals)
    assert (2, 4) in map(tuple, result.cells[1:].tolist())  # it drives through the start cell again
    expected = oracle_lattice_tour_cost(blocked, start, goals, table, 0.0, 0.004)
    assert math.isclose(result.cost, expected, rel_tol=1e-9, abs_tol=1e-9)
    assert_drivable(blocked, table, result, start, goals, 0.0)


def _warehouse_car():
    mission = load_mission(MISSIONS / "warehouse.yaml")
    return mission, replace(mission.vehicle, steering="ackermann", turn_radius_m=0.9)


def test_warehouse_car_route_is_arcs_and_its_waypoints_turn_45_degrees_at_most():
    mission, car = _warehouse_car()
    plan = plan_route(mission.grid, mission.start, mission.goals, mission.start_heading, mission.planner, car)
    table = car_primitives(car.turn_radius_m / mission.grid.resolution)
    blocked = planning_grid(mission.grid, car.radius_m)
    assert plan.primitives is not None
    length = assert_drivable(blocked, table, plan, mission.start, mission.goals, mission.start_heading)
    # Every heading change is an arc of at least TURN_RADIUS, 45 degrees, or 90 (the turn round in an aisle).
    assert all(table[p].turn == 0 or table[p].radius * 0.25 >= 0.9 - 1e-9 for p in plan.primitives.tolist())
    assert math.isclose(plan.metrics.length_m, length * 0.25)
    # Where the planner puts the waypoints (before mending): straight legs that turn at most 45 degrees off
    # the one before inside a primitive, or where a turn meets a straight piece; where two arcs meet, their
    # halves add (two 90-degree arcs in a row: about 60). Every goal is a waypoint.
    marks = np.union1d([0, len(plan.cells) - 1], route_marks(plan.primitives, table))
    points = plan.cells[marks]
    bearings = np.array([compass_of_move(*d) for d in np.diff(points, axis=0).tolist()])
    changes = angle_between(np.concatenate([[mission.start_heading], bearings[:-1]]), bearings)
    ends = primitive_ends(plan.primitives, table).tolist()
    turning = [table[p].turn != 0 for p in plan.primitives.tolist()]
    meet = {ends[i] for i in range(len(ends) - 1) if turning[i] and turning[i + 1]}
    at_meet = np.array([m in meet for m in marks[:-1].tolist()])
    assert changes[~at_meet].max() <= 45.0 + 1e-9 and changes.max() <= 75.0
    assert {*map(tuple, mission.goals)} <= {*map(tuple, plan.cells[plan.marks].tolist())}
    assert plan.drive.faults == 0
    # The pivot route's corners are 90 degrees: that is what the car could not follow.
    pivot = plan_route(mission.grid, mission.start, mission.goals, mission.start_heading, mission.planner,
                       mission.vehicle)
    pivot_bearings = [compass_of_move(*d) for d in np.diff(pivot.cells[pivot.marks], axis=0).tolist()]
    assert angle_between(np.array(pivot_bearings[:-1]), np.array(pivot_bearings[1:])).max() >= 90.0


def test_simulated_car_drives_the_warehouse_clear(tmp_path):
    # ArduPilot's default rover steers like a car: `run` reads it from the vehicle's SERVOn_FUNCTIONs and
    # TURN_RADIUS and plans routes it can drive; the hidden pallet in bay 1 is found and driven round.
    port = free_udp_port()
    stub = subprocess.Popen([sys.executable, "-m", "sitl_stub", "--mission", str(MISSIONS / "warehouse.yaml"),
                             "--connect", f"udpin:127.0.0.1:{port}", "--lockstep", "--frame", "ackermann"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        r = subprocess.run([sys.executable, "-m", "rover_planner", "run", str(MISSIONS / "warehouse.yaml"),
                            "--connect", f"udpout:127.0.0.1:{port}", "--lockstep", "--no-log"],
                           capture_output=True, text=True, timeout=400, cwd=tmp_path)
    finally:
        stub.terminate()
        try:
            stub.communicate(timeout=20)
        finally:
            if stub.poll() is None:
                stub.kill()
                stub.wait(timeout=10)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "steers like a car (TURN_RADIUS 0.9 m): planning routes it can drive" in r.stdout
    summary = r.stdout.strip().splitlines()[-1]
    assert summary.startswith("goal reached") and re.search(r" 0 collisions, 0 clearance violations", summary), \
        summary


def test_simulated_car_runs_the_warehouse_twice_backing_out_where_it_cannot_turn(tmp_path):
    # The first run ends at the start cell facing the south wall, too near it to turn: the second backs out
    # (MAV_CMD_DO_SET_REVERSE in its mission; the stub drives tail first only when told so, as ArduPilot does)
    # and drives its route again; the run waits for the rover to stop after its last goal.
    mission = load_mission(MISSIONS / "warehouse.yaml")
    with simulator_thread(mission, lockstep=True, frame="ackermann") as sim:
        url = f"udpout:127.0.0.1:{sim.link.address[1]}"
        runs = [subprocess.run([sys.executable, "-m", "rover_planner", "run", str(MISSIONS / "warehouse.yaml"),
                                "--connect", url, "--lockstep", "--log", str(tmp_path / f"run{i}.mcap")],
                               capture_output=True, text=True, timeout=400, cwd=tmp_path) for i in (1, 2)]
        stopped = sim.vehicle.speed
    for r in runs:
        assert r.returncode == 0, r.stderr[-2000:]
        summary = r.stdout.strip().splitlines()[-1]
        assert summary.startswith("goal reached") and " 0 collisions, 0 clearance violations" in summary, summary
    assert "backs up" not in runs[0].stdout
    assert re.search(r"plan from \(\d+, \d+\) backs up where it cannot turn round: \d+ of \d+ legs", runs[1].stdout)
    assert stopped < 0.1
    # What reached the vehicle: a DO_SET_REVERSE 1 at item 1, and the rover moving against its heading then.
    reverse_items, backed = [], 0
    with open(tmp_path / "run2.mcap", "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=["/mavlink/MISSION_ITEM_INT",
                                                                         "/mavlink/GLOBAL_POSITION_INT"]):
            d = json.loads(message.data)
            if channel.topic.endswith("MISSION_ITEM_INT") and d["command"] == mavlink.MAV_CMD_DO_SET_REVERSE:
                reverse_items.append((d["seq"], d["param1"]))
            elif channel.topic.endswith("GLOBAL_POSITION_INT") and math.hypot(d["vx"], d["vy"]) > 20:  # cm/s
                moving = math.degrees(math.atan2(d["vy"], d["vx"])) % 360.0
                backed += angle_between(moving, d["hdg"] / 100.0) > 150.0
    assert reverse_items[:2] == [(1, 1.0), (3, 0.0)]
    assert backed >= 5


def test_plan_says_what_it_planned_for_a_car(tmp_path):
    path = tmp_path / "car.yaml"
    path.write_text((MISSIONS / "warehouse.yaml").read_text().replace(
        "wp_radius_m: 0.25}", "wp_radius_m: 0.25, steering: ackermann, turn_radius_m: 0.9}"))
    plan = [sys.executable, "-m", "rover_planner", "plan", str(path)]
    car = subprocess.run(plan, capture_output=True, text=True, timeout=300)
    assert car.returncode == 0, car.stderr
    assert "amended over the car lattice (8 headings, arcs of at least 0.9 m)" in car.stdout
    pivots = subprocess.run([*plan, "--algorithm", "astar"], capture_output=True, text=True, timeout=300)
    assert pivots.returncode == 0, pivots.stderr
    assert "warning: vehicle.steering is ackermann, but astar plans pivot turns the vehicle cannot make" \
        in pivots.stdout
