"""The action dependency graph of a fleet plan: what each rover must wait for, in order rather than time.

Real rovers never keep a planned schedule to the second. Hönig et al. ("Persistent and robust execution
of MAPF schedules in warehouses", 2019) execute a plan by its order instead: for every place two routes
come within reach of each other, the rover that passes first in the plan must have gone on before the
other may come. Here a rover's step k is its move into `cells[k]`; it holds `cells[k]` from the start of
that move until it has arrived in `cells[k + 1]` (fleet.py's conflict rule). For each two rovers a and b
and each of b's steps k whose cell lies within the conflict distance of a cell a holds earlier in the
plan, b's step k depends on a's arrival one cell further: b may start moving into `cells[k]` only once a
has reached the cell after the one that was in reach. Only the latest such arrival of each other rover
is kept per step (a rover's arrivals come in order). The graph of a conflict-free plan is acyclic, so
executing it by these dependencies, at any pace, keeps every two rovers apart and never deadlocks.

Example (two rovers, one waiting at the corridor's bay for the other to pass):
    >>> import numpy as np
    >>> from rover_planner.planning.fleet import FleetMember, plan_fleet
    >>> free = np.zeros((3, 7), dtype=bool); free[0, :] = True; free[1:, 3] = True
    >>> plan = plan_fleet(~free, 1.0, [FleetMember("a", (0, 0), ((6, 0),)), FleetMember("b", (6, 0), ((0, 0),))],
    ...                   gap_m=0.5)
    >>> graph = action_graph(plan, 0.5)
    >>> run_in_order(graph, [len(r.cells) for r in plan.routes], seed=3)   # any pace: every rover arrives
    [7, 11]
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rover_planner.planning.fleet import FleetPlan, occupancy


@dataclass(frozen=True)
class ActionGraph:
    """Per rover and step, the other rovers' arrivals it waits for.

    Attributes:
        waits (list[list[list[tuple[int, int]]]]): waits[b][k]: (rover a, index i) pairs: b's move into its
            cells[k] waits until a has arrived in its cells[i].
        names (list[str]): the rovers' names, in the plan's order.
    """

    waits: list[list[list[tuple[int, int]]]]
    names: list[str]

    def ready(self, b: int, k: int, reached: list[int]) -> bool:
        """Whether rover b may start its move into cells[k], the rovers having reached cells[reached[a]]."""
        return all(reached[a] >= i for a, i in self.waits[b][k])

    @property
    def edges(self) -> int:
        """How many dependencies there are."""
        return sum(len(step) for rover in self.waits for step in rover)


def action_graph(plan: FleetPlan, gap_m: float) -> ActionGraph:
    """The dependencies of `plan` (planned with `gap_m` between footprints), see the module."""
    n = len(plan.routes)
    holds = [occupancy(r) for r in plan.routes]  # per rover: cells and the time each is held from and until
    reach = float(np.max([np.hypot(*np.diff(r.cells, axis=0).T).max(initial=1.0) for r in plan.routes]))
    waits: list[list[list[tuple[int, int]]]] = [[[] for _ in r.cells] for r in plan.routes]
    for a in range(n):
        for b in range(n):
            if a == b:
                continue
            (ca, _, a1), (cb, b0, _) = holds[a], holds[b]
            apart = (plan.radii_m[a] + plan.radii_m[b] + gap_m) / plan.resolution + reach
            close = np.hypot(*(ca[:, None, :] - cb[None, :, :]).transpose(2, 0, 1)) < apart
            # a holds cells[i] before b comes into reach: b's step k waits for a's arrival in cells[i + 1]
            before = close & (a1[:, None] <= b0[None, :] + 1e-9)
            for k in np.nonzero(before.any(axis=0))[0]:
                i = int(np.nonzero(before[:, k])[0].max())
                if i + 1 < len(ca):
                    waits[b][int(k)].append((a, i + 1))
    return ActionGraph(waits, [r.name for r in plan.routes])


def run_in_order(graph: ActionGraph, lengths: list[int], seed: int = 0,
                 watch: Callable[[list[int], list[bool]], None] | None = None,
                 max_events: int = 1_000_000) -> list[int]:
    """Execute the graph at a random pace: at each event a random rover that can act does: one that is moving
    arrives, one that stands starts its next move if the graph lets it (a rover holds both cells while it
    moves). `watch(at, moving)` sees every state: at[r] the index of the cell rover r last reached, moving[r]
    whether it is on its way to the next. Returns how many cells each reached (`lengths` if every rover
    arrived); raises RuntimeError if none can act before then (a deadlock). For checks of the graph."""
    rng = random.Random(seed)
    at = [0] * len(lengths)
    moving = [False] * len(lengths)
    for _ in range(max_events):
        can = [b for b in range(len(lengths)) if moving[b] or (
            at[b] + 1 < lengths[b] and graph.ready(b, at[b] + 1, at))]
        if not can:
            break
        b = rng.choice(can)
        if moving[b]:
            at[b] += 1
        moving[b] = not moving[b]
        if watch is not None:
            watch(at, moving)
    if any(at[b] + 1 < lengths[b] for b in range(len(lengths))):
        raise RuntimeError(f"deadlock: reached {at} of {[n - 1 for n in lengths]}")
    return [r + 1 for r in at]
