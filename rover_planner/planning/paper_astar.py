"""The paper's literal Amended A*: quadrant-restricted successors, f = g + h + p over cells.

At each node only the neighbours towards the goal's quadrant are considered
(east or west by the sign of dx, north or south by the sign of dy; 8-connected
adds the diagonal between them). g is the length so far, h the Euclidean
distance, p the turns so far times the turn cost. A state is a cell alone, so
the first way a cell is reached decides its turn count: the method can return a
route with more cost than the best, and it dead-ends when an obstacle stands
across the goal quadrant. That is reported as PaperMethodStuck, never hidden.

Example:
    >>> import numpy as np
    >>> wall = np.zeros((5, 5), dtype=bool); wall[0:4, 2] = True   # a wall open only at the top
    >>> paper_astar(wall, (0, 0), (4, 0), turn_cost=1.0)
    Traceback (most recent call last):
    ...
    rover_planner.common.errors.PaperMethodStuck: the paper's quadrant method dead-ended after 2 expansions: ...
"""

from __future__ import annotations

import heapq
import math
import time

import numpy as np

from rover_planner.common.errors import PaperMethodStuck, PlanningLimitError
from rover_planner.planning.moves import angle_between, compass_of_move
from rover_planner.planning.search_core import SearchLimits, SearchResult


def quadrant_moves(ox: int, oy: int, connectivity: int) -> list[tuple[int, int]]:
    """The moves the paper considers towards a goal offset (ox, oy) away."""
    sx = (ox > 0) - (ox < 0)
    sy = (oy > 0) - (oy < 0)
    moves = [m for m in ((sx, 0), (0, sy)) if m != (0, 0)]
    if connectivity == 8 and sx and sy:
        moves.append((sx, sy))
    return moves


def paper_astar(
    blocked: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    connectivity: int = 4,
    turn_cost: float = 1.0,
    start_heading: float | None = None,
    limits: SearchLimits = SearchLimits(),
) -> SearchResult:
    """The paper's method on `blocked[y, x]`; raises PaperMethodStuck when it dead-ends."""
    t0 = time.perf_counter()
    height, width = blocked.shape
    gx, gy = goal
    g = {start: 0.0}
    p = {start: 0.0}
    heading: dict[tuple[int, int], float | None] = {start: start_heading}
    parent: dict[tuple[int, int], tuple[int, int] | None] = {start: None}
    closed: set[tuple[int, int]] = set()
    open_list = [(math.dist(start, goal), 0.0, start)]
    expanded = 0
    while open_list:
        _, _, node = heapq.heappop(open_list)
        if node in closed:
            continue
        closed.add(node)
        expanded += 1
        if node == goal:
            cells = []
            n: tuple[int, int] | None = node
            while n is not None:
                cells.append(n)
                n = parent[n]
            return SearchResult(np.array(cells[::-1], dtype=np.int64), g[node] + p[node], expanded,
                                time.perf_counter() - t0, heuristic="euclidean")
        if expanded >= limits.max_expansions:
            raise PlanningLimitError(f"paper method stopped after max_expansions = {limits.max_expansions} expansions")
        if time.perf_counter() - t0 > limits.max_planning_time_s:
            raise PlanningLimitError(
                f"paper method stopped after max_planning_time_s = {limits.max_planning_time_s} s "
                f"({expanded} expansions)"
            )
        x, y = node
        for dx, dy in quadrant_moves(gx - x, gy - y, connectivity):
            nx, ny = x + dx, y + dy
            nxt = (nx, ny)
            if not (0 <= nx < width and 0 <= ny < height) or blocked[ny, nx] or nxt in closed:
                continue
            if dx and dy and (blocked[y, nx] or blocked[ny, x]):
                continue
            bearing = compass_of_move(dx, dy)
            prev = heading[node]
            turn = 0.0 if prev is None else float(angle_between(prev, bearing)) / 90.0
            ng = g[node] + math.hypot(dx, dy)
            np_ = p[node] + turn_cost * turn
            if nxt not in g or ng + np_ < g[nxt] + p[nxt]:
                g[nxt], p[nxt], heading[nxt], parent[nxt] = ng, np_, bearing, node
                heapq.heappush(open_list, (ng + np_ + math.dist(nxt, goal), -ng, nxt))
    raise PaperMethodStuck(
        f"the paper's quadrant method dead-ended after {expanded} expansions: no cell it reached has a free "
        f"neighbour towards goal ({gx},{gy}); --algorithm amended searches all directions"
    )
