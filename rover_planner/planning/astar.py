"""Classic A*: f = g + h over grid cells, the baseline the paper amends.

g is the route length so far, h a consistent lower bound on the length still to
go: by default the tightest for the moves, Manhattan on 4-connected grids and
octile on 8-connected ones; the paper's Euclidean distance on request. Among the
many equally short routes A* returns one; it knows nothing of turns.
8-connected moves never cut a blocked corner.

Example:
    >>> import numpy as np
    >>> blocked = np.zeros((5, 5), dtype=bool); blocked[1:4, 2] = True
    >>> r = astar(blocked, (0, 2), (4, 2), connectivity=4)
    >>> r.cost
    8.0
"""

from __future__ import annotations

import numpy as np

from rover_planner.planning.moves import neighbourhood
from rover_planner.planning.search_core import (
    H_EUCLIDEAN,
    H_MANHATTAN,
    H_OCTILE,
    SearchLimits,
    SearchResult,
    SearchWorkspace,
)

HEURISTICS = ("auto", "euclidean", "manhattan", "octile")


def heuristic_kind(name: str, connectivity: int) -> int:
    """The kernel's distance heuristic for `name`; 'auto' is the tightest admissible one for the moves
    (Manhattan on 4-connected grids, octile on 8-connected), which expands the fewest states."""
    if name == "auto":
        return H_OCTILE if connectivity == 8 else H_MANHATTAN
    if name == "manhattan" and connectivity == 8:
        raise ValueError("the manhattan heuristic over-estimates on an 8-connected grid; use octile")
    kinds = {"euclidean": H_EUCLIDEAN, "manhattan": H_MANHATTAN, "octile": H_OCTILE}
    if name not in kinds:
        raise ValueError(f"unknown heuristic {name!r}; choose one of {', '.join(HEURISTICS)}")
    return kinds[name]


class AStar:
    """Classic A* bound to one map, reusing its buffers across queries; `cell_cost[y, x]` (cells of
    driving) is paid on entering a cell, as SearchWorkspace says.

    Example:
        >>> import numpy as np
        >>> planner = AStar(np.zeros((4, 4), dtype=bool), connectivity=8)
        >>> round(planner.plan((0, 0), (3, 3)).cost, 6)
        4.242641
    """

    def __init__(self, blocked: np.ndarray, connectivity: int = 4, heuristic: str = "auto",
                 cell_cost: np.ndarray | None = None) -> None:
        self.h_kind = heuristic_kind(heuristic, connectivity)
        self.workspace = SearchWorkspace(blocked, neighbourhood(connectivity), n_headings=1, cell_cost=cell_cost)

    def plan(
        self, start: tuple[int, int], goal: tuple[int, int], limits: SearchLimits = SearchLimits()
    ) -> SearchResult | None:
        """Shortest route from start to goal (x, y); None if unreachable."""
        return self.workspace.run(start, goal, turns=None, start_g=_NO_TURN, h_kind=self.h_kind, limits=limits)


_NO_TURN = np.zeros(1)


def astar(
    blocked: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    connectivity: int = 4,
    heuristic: str = "auto",
    limits: SearchLimits = SearchLimits(),
) -> SearchResult | None:
    """Shortest route on `blocked[y, x]` from start to goal (x, y); None if unreachable."""
    return AStar(blocked, connectivity, heuristic).plan(start, goal, limits)
