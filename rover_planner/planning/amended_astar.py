"""Amended A*: f = g + h + p, searched exactly over (cell, heading).

The paper adds p(n), the number of turns taken to reach n, to A*'s f = g + h so
that routes with fewer turns win. Done naively over cells alone the turn count
depends on how a cell was entered, and the search loses optimality. Here each
state is a (cell, heading) pair, so p is exact:

- g(n): route length to n, in cells;
- p(n): the heading changes so far, priced by turn_cost.py: the paper's
  ``turn_cost * degrees / 90`` (a 90-degree turn costing one `turn_cost`, a U-turn
  two, a 45-degree change half), or the time each change loses the rover (a pivot
  stops, turns and restarts; a gentle corner is driven through), as cells driven in
  that time; with a given start heading the first rotation counts;
- h(n): a consistent lower bound on the rest: distance to the goal plus the least
  cost of T degrees of heading change, where T is the least heading change any route
  from n's heading must still make. T comes from a table over the goal's *quadrant*
  (sign of dx, dy and, 8-connected, which of |dx|, |dy| is larger): the moves a
  route uses must positively span the goal offset, and T is the cheapest sweep
  of headings from the current one that visits such a set. This is the paper's
  quadrant idea used only as a bound, so it cannot lose optimality or completeness.

Two exact reductions keep the 4x (or 8x) state space affordable: a state is pruned
when the rover can already stand in the same cell facing another way for less than
that g minus the most any next move costs more from there (it is dominated), and ties on f
go to the deepest state (the search core's radix heap pops equal keys last-in
first-out). Tours over several goals are solved exactly by dynamic programming over
the arrival heading at each goal (`plan_tour`).

Example:
    >>> import numpy as np
    >>> free = np.zeros((4, 4), dtype=bool)
    >>> r = amended_astar(free, (0, 0), (3, 3), turn_cost=5.0)
    >>> r.cost   # 6 cells and one 90-degree turn
    11.0
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial

import numpy as np

from rover_planner.planning.astar import heuristic_kind
from rover_planner.planning.moves import neighbourhood
from rover_planner.planning.search_core import DistanceField, SearchLimits, SearchResult, SearchWorkspace
from rover_planner.planning.turn_cost import TurnCosts

# `auto` turns to the distance field after this many expansions per free cell of the map: by then the
# search has spent about what the reverse search costs (~0.3 of an expansion per cell), so it pays
# for itself on long searches and costs little on short ones (benchmarks/README.md).
FIELD_AFTER_PER_CELL = 1.0
FIELD_CACHE_BYTES = 1 << 30  # distance fields kept per planner, most recently used first


class AmendedAStar:
    """Amended A* bound to one map, reusing its buffers across queries.

    With `replanning=True` it keeps Adaptive A*'s learned heuristic towards the last
    goal, so that after `block()` adds obstacles (as the rover discovers them) a plan
    from the rover's current cell and heading expands only what the change affects.
    `cell_cost[y, x]` (cells of driving) is paid on entering a cell, as SearchWorkspace says.

    `heuristic`: `manhattan` (4-connected), `octile` or `euclidean` plus the turn bound; `field`,
    the exact distance to the goal over cells from one reverse search (SearchWorkspace.distance_field)
    plus the turn bound; or `auto`, the tightest geometric one, switching to the field when the
    search has run long enough for the reverse search to pay. Fields are kept per goal (tours come
    back to goals, replans go to the same one) and stay valid lower bounds after `block()`; a goal
    with a field kept uses it at once.

    Example:
        >>> import numpy as np
        >>> planner = AmendedAStar(np.zeros((6, 6), dtype=bool), turn_cost=3.0, replanning=True)
        >>> planner.plan((0, 0), (0, 5)).cells[:, 1].tolist()
        [0, 1, 2, 3, 4, 5]
        >>> planner.block(np.array([[0, 3]]))          # an obstacle appears ahead
        >>> again = planner.plan((0, 1), (0, 5), start_heading=0.0)
        >>> [0, 3] in again.cells.tolist(), again.cost   # round it: 6 cells and three 90-degree turns
        (False, 15.0)
    """

    def __init__(
        self,
        blocked: np.ndarray,
        connectivity: int = 4,
        turn_cost: float | TurnCosts = 1.0,
        heuristic: str = "auto",
        replanning: bool = False,
        cell_cost: np.ndarray | None = None,
    ) -> None:
        self.moves = neighbourhood(connectivity)
        if not isinstance(turn_cost, TurnCosts):
            if turn_cost < 0:
                raise ValueError(f"turn_cost must be >= 0, not {turn_cost}")
            turn_cost = TurnCosts.linear(self.moves, turn_cost)
        self.turns = turn_cost
        self.heuristic = heuristic
        self.h_kind = heuristic_kind("auto" if heuristic == "field" else heuristic, connectivity)
        self.workspace = SearchWorkspace(blocked, self.moves, n_headings=connectivity, learn=replanning,
                                         cell_cost=cell_cost)
        self.field_after = int(FIELD_AFTER_PER_CELL * np.count_nonzero(~np.asarray(blocked, dtype=bool)))
        self.fields: dict[tuple[int, int], DistanceField] = {}  # most recently used last

    def block(self, cells: np.ndarray) -> None:
        """Mark (N, 2) cells (x, y) as obstacles for the following plans."""
        index = self.workspace.block(cells)
        for kept in self.fields.values():
            kept.block(index)

    def _field(self, goal: tuple[int, int]) -> DistanceField:
        """The distance field to `goal`: kept, or computed and kept (dropping the least recently used
        beyond FIELD_CACHE_BYTES)."""
        kept = self.fields.pop(goal, None)
        if kept is None:
            kept = self.workspace.distance_field(goal)
            per_field = kept.dist.nbytes + kept.dead.nbytes
            while self.fields and (len(self.fields) + 1) * per_field > FIELD_CACHE_BYTES:
                del self.fields[next(iter(self.fields))]
        self.fields[goal] = kept
        return kept

    def _field_plan(self, goal: tuple[int, int]) -> tuple[Callable[[], DistanceField] | None, int]:
        """Whether and when the search towards `goal` turns to the distance field."""
        if self.heuristic not in ("auto", "field"):
            return None, 0
        source = partial(self._field, goal)
        if self.heuristic == "field" or goal in self.fields:
            return source, 0
        return source, self.field_after

    def plan(
        self,
        start: tuple[int, int],
        goal: tuple[int, int],
        start_heading: float | None = None,
        limits: SearchLimits = SearchLimits(),
    ) -> SearchResult | None:
        """Route minimising length + its heading changes' cost (cells); None if unreachable.

        `start_heading` is a compass bearing in degrees (0 = north, 90 = east).
        """
        source, after = self._field_plan(goal)
        return self.workspace.run(
            start, goal, turns=self.turns, start_g=self.turns.start_costs(self.moves, start_heading),
            h_kind=self.h_kind, limits=limits, field_source=source, field_after=after,
        )

    def plan_tour(
        self,
        start: tuple[int, int],
        goals: list[tuple[int, int]],
        start_heading: float | None = None,
        limits: SearchLimits = SearchLimits(),
    ) -> tuple[SearchResult | None, int]:
        """The cheapest route visiting `goals` in order, exactly, and the index of the first
        unreachable goal (len(goals) when all are reached).

        Legs are coupled only by the heading the rover arrives in, so each leg except the
        last reports its best arrival per heading (turning on the spot bounds how many are
        worth it), and the next leg starts from all of them: dynamic programming over legs.
        """
        turn = self.turns.change  # turning in place at a goal: the same stop, pivot and go

        def leg(here: tuple[int, int], goal: tuple[int, int], start_g: np.ndarray,
                collect: bool) -> SearchResult | None:
            source, after = self._field_plan(goal)
            return self.workspace.run(here, goal, turns=self.turns, start_g=start_g, h_kind=self.h_kind, limits=limits,
                                      collect_arrivals=float(turn.max()) if collect else None, field_source=source,
                                      field_after=after)

        return tour_over_headings(leg, start, goals, self.turns.start_costs(self.moves, start_heading), turn)


Leg = Callable[[tuple[int, int], tuple[int, int], np.ndarray, bool], SearchResult | None]


def tour_over_headings(leg: Leg, start: tuple[int, int], goals: list[tuple[int, int]], start_g: np.ndarray,
                       turn: np.ndarray) -> tuple[SearchResult | None, int]:
    """The cheapest route visiting `goals` in order, by dynamic programming over the heading each leg
    arrives in, and the index of the first unreachable goal (len(goals) when all are reached).

    `leg(here, goal, start_g, collect)` searches one leg from `here`, already facing heading k for
    start_g[k], reporting with `collect` its best arrival per heading (SearchResult.arrivals);
    `turn[j, k]` is what turning on the spot at a goal from heading j to k costs (inf: it cannot).
    """
    t0 = time.perf_counter()
    headings = np.arange(len(start_g))
    legs: list[tuple[SearchResult, np.ndarray]] = []  # each leg, and which arrival realises each heading
    here, expanded = start, 0
    for i, goal in enumerate(goals):
        if goal == here:  # a repeated goal: nothing to drive
            continue
        last = all(g == goal for g in goals[i:])
        route = leg(here, goal, start_g, not last)
        if route is None:
            return None, i
        expanded += route.expanded
        arrived = np.full(len(start_g), np.inf)
        for k, arrival in route.arrivals.items():
            arrived[k] = arrival.cost
        # Facing k at the goal costs the best arrival plus turning on the spot from it.
        total = arrived[:, None] + turn
        via = np.argmin(total, axis=0)
        start_g = total[via, headings]
        legs.append((route, via))
        here = goal
    if not legs:
        return SearchResult(np.array([start], dtype=np.int64), 0.0, 0, time.perf_counter() - t0,
                            heuristic="none"), len(goals)
    # Walk back from the last leg: each leg began in the heading the previous one realised.
    final = legs[-1][0]
    pieces, primitives = [final.cells], [final.primitives]
    heading = final.start_heading
    for route, via in reversed(legs[:-1]):
        arrival = route.arrivals[int(via[heading])]
        pieces.append(arrival.cells[:-1])
        primitives.append(arrival.primitives)
        heading = arrival.start_heading
    # Each leg decides its own heuristic; say each one used, in order, once.
    heuristic = ", ".join(dict.fromkeys(route.heuristic for route, _ in legs))
    return SearchResult(np.concatenate(pieces[::-1]), final.cost, expanded, time.perf_counter() - t0, heading,
                        primitives=np.concatenate(primitives[::-1]), heuristic=heuristic,
                        field_s=sum(route.field_s for route, _ in legs)), len(goals)


def amended_astar(
    blocked: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    connectivity: int = 4,
    turn_cost: float | TurnCosts = 1.0,
    start_heading: float | None = None,
    heuristic: str = "auto",
    limits: SearchLimits = SearchLimits(),
) -> SearchResult | None:
    """Route minimising length + turn_cost * heading change / 90 (cells), or with TurnCosts their
    cost; None if unreachable.

    `start_heading` is a compass bearing in degrees (0 = north, 90 = east).
    """
    return AmendedAStar(blocked, connectivity, turn_cost, heuristic).plan(start, goal, start_heading, limits)
