"""A brute-force Dijkstra over (cell, heading), written independently of the planner.

It knows nothing of heuristics, pruning or flat arrays: every move from every
state, U-turns included, with the route cost defined in the issue.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable

import numpy as np

DIRS4 = [(0, 1), (1, 0), (0, -1), (-1, 0)]
DIRS8 = [(0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1)]


def _bearing(dx: int, dy: int) -> float:
    return math.degrees(math.atan2(dx, dy)) % 360.0


def _turn(a: float, b: float) -> float:
    d = abs(a - b) % 360.0
    return min(d, 360.0 - d)


def _done_after(goals: list[tuple[int, int]], x: int, y: int, done: int) -> int:
    """How many goals are done once the route stands on (x, y), having done `done` of them."""
    while done < len(goals) and goals[done] == (x, y):
        done += 1
    return done


def move_allowed(blocked: np.ndarray, x: int, y: int, dx: int, dy: int) -> bool:
    h, w = blocked.shape
    nx, ny = x + dx, y + dy
    if not (0 <= nx < w and 0 <= ny < h) or blocked[ny, nx]:
        return False
    return not (dx and dy and (blocked[y, nx] or blocked[ny, x]))


Price = Callable[[float], float]  # degrees of heading change -> cells


def oracle_cost(
    blocked: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    connectivity: int,
    turn_cost: float | Price,
    start_heading: float | None,
    start_turn: Price | None = None,
    cell_cost: np.ndarray | None = None,
) -> float | None:
    """Least `length + turn_cost * heading change / 90` from start to goal, in cells; or, with a
    function `turn_cost`, length plus its price of each heading change (`start_turn` pricing the
    first one off the start heading), plus `cell_cost[y, x]` for every cell entered."""
    return oracle_tour_cost(blocked, start, [goal], connectivity, turn_cost, start_heading, start_turn, cell_cost)

def oracle_tour_cost(
    blocked: np.ndarray,
    start: tuple[int, int],
    goals: list[tuple[int, int]],
    connectivity: int,
    turn_cost: float | Price,
    start_heading: float | None,
    start_turn: Price | None = None,
    cell_cost: np.ndarray | None = None,
) -> float | None:
    """Least cost of a route visiting `goals` in order: Dijkstra over (cell, heading, goals done)."""
    dirs = DIRS4 if connectivity == 4 else DIRS8
    price = turn_cost if callable(turn_cost) else (lambda degrees: turn_cost * degrees / 90.0)
    first_price = start_turn or price

    d0 = _done_after(goals, start[0], start[1], 0)
    best: dict[tuple[int, int, float | None, int], float] = {(start[0], start[1], start_heading, d0): 0.0}
    heap: list[tuple[float, int, int, float | None, int]] = [(0.0, start[0], start[1], start_heading, d0)]
    while heap:
        c, x, y, hd, done = heapq.heappop(heap)
        if c > best.get((x, y, hd, done), math.inf):
            continue
        if done == len(goals):
            return c
        for dx, dy in dirs:
            if not move_allowed(blocked, x, y, dx, dy):
                continue
            b = _bearing(dx, dy)
            first = (x, y) == start and c == 0.0 and hd == start_heading
            turn = 0.0 if hd is None else (first_price if first else price)(_turn(hd, b))
            nc = c + math.hypot(dx, dy) + turn + (0.0 if cell_cost is None else cell_cost[y + dy, x + dx])
            nd = _done_after(goals, x + dx, y + dy, done)
            key = (x + dx, y + dy, b, nd)
            if nc < best.get(key, math.inf) - 1e-12:
                best[key] = nc
                heapq.heappush(heap, (nc, x + dx, y + dy, b, nd))
    return None


def oracle_lattice_tour_cost(
    blocked: np.ndarray,
    start: tuple[int, int],
    goals: list[tuple[int, int]],
    primitives: tuple,
    start_heading: float | None,
    change_cost: float,
    cell_cost: np.ndarray | None = None,
    cusp_cost: float = 0.0,
    reverse_penalty: float = 1.0,
) -> float | None:
    """Least cost of a car route over `goals` in order, by Dijkstra over (cell, heading, goals done): every
    primitive from every state whose `clear` cells are all on the map and free, costing its length
    (`reverse_penalty` times that backing up), `change_cost` per 45 degrees it turns, `cusp_cost` if it
    changes gear, and `cell_cost` of its swept cells; starting in the heading nearest `start_heading` (any
    without one), in either gear if the primitives reverse, never turning on the spot."""
    h, w = blocked.shape

    nearest = range(8) if start_heading is None else [min(range(8), key=lambda k: (_turn(45.0 * k, start_heading), k))]
    gears = (0, 8) if any(p.reverse for p in primitives) else (0,)
    first = [k + gear for k in nearest for gear in gears]
    d0 = _done_after(goals, *start, 0)
    best = {(start[0], start[1], k, d0): 0.0 for k in first}
    heap = [(0.0, start[0], start[1], k, d0) for k in first]
    while heap:
        c, x, y, k, done = heapq.heappop(heap)
        if c > best.get((x, y, k, done), math.inf):
            continue
        if done == len(goals):
            return c
        for p in primitives:
            if p.start != k:
                continue
            cells = [(x + int(dx), y + int(dy)) for dx, dy in p.clear]
            if not all(0 <= cx < w and 0 <= cy < h and not blocked[cy, cx] for cx, cy in cells):
                continue
            nc = c + p.length * (reverse_penalty if p.reverse else 1.0) + change_cost * abs(p.turn) + cusp_cost * p.cusp
            if cell_cost is not None:
                nc += sum(cell_cost[y + int(dy), x + int(dx)] for dx, dy in p.swept)
            nx, ny = x + p.dx, y + p.dy
            key = (nx, ny, p.end, _done_after(goals, nx, ny, done))
            if nc < best.get(key, math.inf) - 1e-12:
                best[key] = nc
                heapq.heappush(heap, (nc, *key))
    return None
