"""Replanning after obstacles appear: exactly the cost a fresh search finds, with fewer expansions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dijkstra_oracle import oracle_cost
from hypothesis import given
from hypothesis import strategies as st

from rover_planner.planning.amended_astar import AmendedAStar
from rover_planner.planning.route import move_bearings


@pytest.mark.parametrize("heuristic", ["auto", "field"])
@pytest.mark.parametrize("connectivity", [4, 8])
def test_learned_heuristic_replans_exactly(connectivity: int, heuristic: str) -> None:
    rng = np.random.default_rng(3)
    blocked = rng.random((160, 160)) < 0.2
    start, goal = (5, 5), (150, 150)
    blocked[start[1], start[0]] = blocked[goal[1], goal[0]] = False
    learner = AmendedAStar(blocked, connectivity, turn_cost=3.0, heuristic=heuristic, replanning=True)
    first = learner.plan(start, goal)
    assert first is not None
    kept = learner.fields.get(goal)
    saved = 0
    here, heading = start, None
    for step in range(4):
        # The rover drives a way along the route, then sees obstacles just ahead of it.
        route = learner.plan(here, goal, heading)
        assert route is not None
        i = min(12, len(route.cells) - 6)
        here = tuple(int(v) for v in route.cells[i])
        heading = float(move_bearings(route.cells[i - 1 : i + 1])[0])
        ahead = route.cells[i + 2 : i + 4]
        learner.block(ahead)
        blocked[ahead[:, 1], ahead[:, 0]] = True
        # The same search without the learned heuristic (and, like it, without dominance pruning).
        fresh = AmendedAStar(blocked, connectivity, turn_cost=3.0, replanning=True).plan(here, goal, heading)
        again = learner.plan(here, goal, heading)
        if heuristic == "field":  # the field computed for the first plan, kept valid by block()
            assert learner.fields[goal] is kept
            assert again is None or again.heuristic == "field"
        if fresh is None:
            assert again is None
            return
        assert again is not None
        assert again.cost == pytest.approx(fresh.cost, abs=1e-9), f"replan {step} lost optimality"
        pruned = AmendedAStar(blocked, connectivity, turn_cost=3.0).plan(here, goal, heading)
        assert pruned is not None and pruned.cost == pytest.approx(fresh.cost, abs=1e-9)
        assert not blocked[again.cells[:, 1], again.cells[:, 0]].any()
        saved += fresh.expanded - again.expanded
    assert saved > 0


@given(
    st.integers(0, 2**31 - 1),
    st.sampled_from([4, 8]),
    st.sampled_from([0.0, 1.0, 3.0]),
    st.lists(st.tuples(st.integers(0, 11), st.integers(0, 11)), min_size=1, max_size=12),
    st.sampled_from(["auto", "field"]),
)
def test_replanning_matches_oracle_on_random_grids(seed, connectivity, turn_cost, new_obstacles, heuristic):
    # With `field`, the replan reuses the distance field computed before the obstacles appeared.
    blocked = np.random.default_rng(seed).random((12, 12)) < 0.2
    start, goal = (0, 0), (11, 11)
    blocked[0, 0] = blocked[11, 11] = False
    learner = AmendedAStar(blocked, connectivity, turn_cost, heuristic=heuristic, replanning=True)
    first = learner.plan(start, goal)
    if first is None or len(first.cells) < 3:
        return
    here = tuple(int(v) for v in first.cells[1])
    heading = float(move_bearings(first.cells[:2])[0])
    cells = np.array([c for c in new_obstacles if c not in (here, goal)], dtype=np.int64).reshape(-1, 2)
    learner.block(cells)
    blocked[cells[:, 1], cells[:, 0]] = True
    expected = oracle_cost(blocked, here, goal, connectivity, turn_cost, heading)
    again = learner.plan(here, goal, heading)
    if expected is None:
        assert again is None
    else:
        assert again is not None and math.isclose(again.cost, expected, abs_tol=1e-9)
