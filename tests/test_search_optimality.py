"""astar and amended against a brute-force Dijkstra oracle on random small grids."""

from __future__ import annotations

import itertools
import math

import numpy as np
from dijkstra_oracle import move_allowed, oracle_cost, oracle_tour_cost
from hypothesis import given
from hypothesis import strategies as st

from rover_planner.planning.amended_astar import AmendedAStar
from rover_planner.planning.astar import AStar, astar
from rover_planner.planning.moves import neighbourhood
from rover_planner.planning.route import route_metrics
from rover_planner.planning.search_core import H_MANHATTAN, SearchWorkspace
from rover_planner.planning.turn_cost import PivotModel, TurnCosts


@st.composite
def grid_problems(draw: st.DrawFn) -> tuple[np.ndarray, tuple[int, int], tuple[int, int]]:
    w = draw(st.integers(2, 9))
    h = draw(st.integers(2, 9))
    density = draw(st.sampled_from([0.0, 0.15, 0.3, 0.45]))
    seed = draw(st.integers(0, 2**31 - 1))
    blocked = np.random.default_rng(seed).random((h, w)) < density
    cells = [(x, y) for y in range(h) for x in range(w)]
    start = draw(st.sampled_from(cells))
    goal = draw(st.sampled_from(cells))
    blocked[start[1], start[0]] = False
    blocked[goal[1], goal[0]] = False
    return blocked, start, goal


# How amended finds its heuristic: the geometric one alone (`auto` on a search too short to switch),
# the distance field from the first expansion, or the field taken up after a few expansions (the
# open list re-keyed mid-search).
HEURISTIC_MODES = st.one_of(st.sampled_from(["geometric", "field"]), st.integers(1, 12))


def amended_planner(blocked: np.ndarray, connectivity: int, turns: float | TurnCosts, mode: str | int,
                    cell_cost: np.ndarray | None = None) -> AmendedAStar:
    planner = AmendedAStar(blocked, connectivity, turns, "field" if mode == "field" else "auto", cell_cost=cell_cost)
    planner.field_after = mode if isinstance(mode, int) else 10**9
    return planner


def assert_heuristic(result, mode: str | int, connectivity: int) -> None:
    geometric = "manhattan" if connectivity == 4 else "octile"
    if mode == "field":
        assert result.heuristic == "field"
    elif mode == "geometric" or result.expanded <= mode:
        assert result.heuristic == geometric
    else:
        assert result.heuristic == f"{geometric}+field"


def assert_valid_route(
    blocked: np.ndarray, cells: np.ndarray, start: tuple[int, int], goal: tuple[int, int]
) -> None:
    assert tuple(cells[0]) == start and tuple(cells[-1]) == goal
    for (x0, y0), (x1, y1) in itertools.pairwise(cells):
        dx, dy = int(x1 - x0), int(y1 - y0)
        assert max(abs(dx), abs(dy)) == 1, "route cells are not neighbours"
        assert move_allowed(blocked, int(x0), int(y0), dx, dy), "route crosses a blocked cell or corner"


@given(grid_problems(), st.sampled_from([4, 8]))
def test_astar_matches_oracle(problem, connectivity):
    blocked, start, goal = problem
    expected = oracle_cost(blocked, start, goal, connectivity, 0.0, None)
    result = astar(blocked, start, goal, connectivity)
    if expected is None:
        assert result is None
        return
    assert result is not None
    assert math.isclose(result.cost, expected, abs_tol=1e-9)
    assert_valid_route(blocked, result.cells, start, goal)
    assert math.isclose(route_metrics(result.cells, 1.0, 0.0, None).length_m, expected, abs_tol=1e-9)


@given(
    grid_problems(),
    st.sampled_from([4, 8]),
    st.sampled_from([0.0, 0.3, 1.0, 2.5, 7.0]),
    st.one_of(st.none(), st.sampled_from([0.0, 90.0, 180.0, 270.0, 45.0, 30.0, 333.0])),
    HEURISTIC_MODES,
)
def test_amended_matches_oracle(problem, connectivity, turn_cost, start_heading, mode):
    blocked, start, goal = problem
    expected = oracle_cost(blocked, start, goal, connectivity, turn_cost, start_heading)
    result = amended_planner(blocked, connectivity, turn_cost, mode).plan(start, goal, start_heading)
    if expected is None:
        assert result is None
        return
    assert result is not None
    assert math.isclose(result.cost, expected, abs_tol=1e-9)
    if start != goal:
        assert_heuristic(result, mode, connectivity)
    assert_valid_route(blocked, result.cells, start, goal)
    # The reported cost is the cost of the route actually returned.
    m = route_metrics(result.cells, 1.0, turn_cost, start_heading)
    assert math.isclose(m.cost_m, expected, abs_tol=1e-9)


@given(
    grid_problems(),
    st.lists(st.tuples(st.integers(0, 8), st.integers(0, 8)), min_size=1, max_size=3),
    st.sampled_from([4, 8]),
    st.sampled_from([0.0, 1.0, 2.5, 7.0]),
    st.one_of(st.none(), st.sampled_from([0.0, 90.0, 200.5])),
    HEURISTIC_MODES,
)
def test_amended_tour_matches_oracle(problem, more_goals, connectivity, turn_cost, start_heading, mode):
    blocked, start, goal = problem
    h, w = blocked.shape
    goals = [goal] + [(x % w, y % h) for x, y in more_goals]
    for gx, gy in goals:
        blocked[gy, gx] = False
    expected = oracle_tour_cost(blocked, start, goals, connectivity, turn_cost, start_heading)
    result, reached = amended_planner(blocked, connectivity, turn_cost, mode).plan_tour(start, goals, start_heading)
    if expected is None:
        assert result is None and reached < len(goals)
        return
    assert result is not None and reached == len(goals)
    assert math.isclose(result.cost, expected, abs_tol=1e-9)
    cells = [tuple(c) for c in result.cells.tolist()]
    assert cells[0] == start and cells[-1] == goals[-1]
    i = 0  # the goals are visited in order
    for c in cells:
        while i < len(goals) and c == goals[i]:
            i += 1
    assert i == len(goals)
    assert_valid_route(blocked, result.cells, start, goals[-1])
    assert math.isclose(route_metrics(result.cells, 1.0, turn_cost, start_heading).cost_m, expected, abs_tol=1e-9)


pivot_models = st.builds(
    PivotModel,
    speed_m_s=st.sampled_from([0.5, 1.5, 3.0]),
    accel_m_s2=st.sampled_from([0.5, 1.0, 2.0]),
    pivot_rate_deg_s=st.sampled_from([30.0, 60.0, 120.0]),
    pivot_angle_deg=st.sampled_from([0.0, 30.0, 60.0, 100.0, 150.0]),
    pivot_delay_s=st.sampled_from([0.0, 0.5]),
)


def _prices(model: PivotModel, resolution: float) -> tuple:
    per_s = model.speed_m_s / resolution
    return (lambda d: per_s * float(model.lost_s(d))), (lambda d: per_s * float(model.start_s(d)))


@given(
    grid_problems(),
    st.lists(st.tuples(st.integers(0, 8), st.integers(0, 8)), max_size=2),
    st.sampled_from([4, 8]),
    pivot_models,
    st.sampled_from([0.25, 1.0]),
    st.one_of(st.none(), st.sampled_from([0.0, 90.0, 45.0, 200.5])),
    HEURISTIC_MODES,
)
def test_time_cost_tours_match_oracle(problem, more_goals, connectivity, model, resolution, start_heading, mode):
    # The travel-time cost (pivots above WP_PIVOT_ANGLE, corners driven through) is not linear in the
    # degrees turned: the dominance margin and the turn bound must stay exact for it too.
    blocked, start, goal = problem
    h, w = blocked.shape
    goals = [goal] + [(x % w, y % h) for x, y in more_goals]
    for gx, gy in goals:
        blocked[gy, gx] = False
    turn, first = _prices(model, resolution)
    expected = oracle_tour_cost(blocked, start, goals, connectivity, turn, start_heading, first)
    turns = TurnCosts.travel_time(neighbourhood(connectivity), model, resolution)
    planner = amended_planner(blocked, connectivity, turns, mode)
    result, reached = planner.plan_tour(start, goals, start_heading)
    if expected is None:
        assert result is None and reached < len(goals)
        return
    assert result is not None and reached == len(goals)
    assert math.isclose(result.cost, expected, rel_tol=1e-9, abs_tol=1e-9)
    assert_valid_route(blocked, result.cells, start, goals[-1])
    if len(goals) == 1:
        # Again towards the same goal: a field the tour computed is reused from the first expansion.
        single = planner.plan(start, goal, start_heading)
        assert single is not None and math.isclose(single.cost, expected, rel_tol=1e-9, abs_tol=1e-9)
        if start != goal and goal in planner.fields:
            assert single.heuristic == "field"


@given(grid_problems(), st.sampled_from([4, 8]), st.sampled_from([0.0, 2.5]), st.integers(0, 2**31 - 1),
       HEURISTIC_MODES)
def test_cell_costs_match_oracle(problem, connectivity, turn_cost, seed, mode):
    # The soft clearance margin: a cost paid on entering each cell, for astar and amended alike.
    blocked, start, goal = problem
    cell_cost = np.random.default_rng(seed).choice([0.0, 0.5, 3.0], size=blocked.shape)
    for algorithm in ("astar", "amended"):
        tc = 0.0 if algorithm == "astar" else turn_cost
        expected = oracle_cost(blocked, start, goal, connectivity, tc, None, cell_cost=cell_cost)
        if algorithm == "astar":
            result = AStar(blocked, connectivity, cell_cost=cell_cost).plan(start, goal)
        else:
            result = amended_planner(blocked, connectivity, turn_cost, mode, cell_cost).plan(start, goal)
        if expected is None:
            assert result is None
            continue
        assert result is not None and math.isclose(result.cost, expected, abs_tol=1e-9)
        assert_valid_route(blocked, result.cells, start, goal)


@given(grid_problems(), st.sampled_from([4, 8]), st.integers(0, 2**31 - 1), st.booleans())
def test_distance_field_is_the_oracles_distance(problem, connectivity, seed, costly):
    # The reverse search over cells: from every cell, the least length (and entry costs) to the goal.
    blocked, _, goal = problem
    cell_cost = np.random.default_rng(seed).choice([0.0, 0.5, 3.0], size=blocked.shape) if costly else None
    planner = AmendedAStar(blocked, connectivity, 1.0, cell_cost=cell_cost)
    field = planner.workspace.distance_field(goal)
    h, w = blocked.shape
    for y in range(h):
        for x in range(w):
            c = planner.workspace.cell_index(x, y)
            expected = None if blocked[y, x] else oracle_cost(blocked, (x, y), goal, connectivity, 0.0, None,
                                                             cell_cost=cell_cost)
            if expected is None:
                assert field.dist[c] == math.inf and field.dead[c] == 1
            else:
                assert math.isclose(field.dist[c], expected, abs_tol=1e-9) and field.dead[c] == 0


def test_a_route_back_through_the_start_may_turn_there():
    # Found by the time-cost property test: the start cell is passed again on the way to the second goal.
    # When the start was itself a state (which may only leave in the heading it paid for), the later pass
    # through it, facing the same way, shared that state and could not turn: 12.026 against 10.022.
    blocked = np.zeros((3, 6), dtype=bool)
    model = PivotModel(0.5, 0.5, 30.0, 100.0, 0.0)
    turn, first = _prices(model, 0.25)
    goals = [(5, 0), (0, 0)]
    expected = oracle_tour_cost(blocked, (5, 1), goals, 4, turn, 45.0, first)
    turns = TurnCosts.travel_time(neighbourhood(4), model, 0.25)
    result, reached = AmendedAStar(blocked, 4, turns).plan_tour((5, 1), goals, 45.0)
    assert reached == 2 and math.isclose(result.cost, expected, rel_tol=1e-9)


def test_a_workspace_hands_its_clean_state_buffers_to_the_next_of_its_size_never_to_one_alive():
    # Replans and repeated queries skip writing g afresh: the buffers of a workspace gone go to the next one of
    # the same size, reset by its searches; two workspaces alive at once never share them.
    import gc

    blocked = np.zeros((40, 40), dtype=bool)
    blocked[5:35, 20] = True
    first = SearchWorkspace(blocked, neighbourhood(4), n_headings=4)
    second = SearchWorkspace(blocked, neighbourhood(4), n_headings=4)
    assert first.g is not second.g
    cost = first.run((0, 0), (39, 39), turns=None, start_g=np.zeros(4), h_kind=H_MANHATTAN).cost
    kept = first.g
    del first
    gc.collect()
    third = SearchWorkspace(blocked, neighbourhood(4), n_headings=4)
    assert third.g is kept and np.isinf(third.g).all() and not third.flags.any()
    assert third.run((0, 0), (39, 39), turns=None, start_g=np.zeros(4), h_kind=H_MANHATTAN).cost == cost
    del third
    gc.collect()
    assert SearchWorkspace(blocked[:30], neighbourhood(4), n_headings=4).g is not kept  # another size: fresh
    assert SearchWorkspace(blocked, neighbourhood(4), n_headings=4).g is not kept  # and the kept set went with it
