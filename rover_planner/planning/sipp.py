"""Safe Interval Path Planning (SIPP, Phillips and Likhachev 2011) over (cell, heading, safe interval):
one rover's fastest route through cells that others hold at known times, compiled (numba).

A cell's safe intervals are the stretches of time nobody else holds it (`Reservations`: what others
hold, each cell from one time until another). A state is a cell, the heading the rover entered it in
and the safe interval it arrived in; its g is the arrival time, and the earliest arrival dominates,
since a rover can always wait. From a state the rover may turn (its PivotModel time: a pivot stops it;
a gentler corner next to nothing; off the start heading, `start_s`), wait as long as its cell stays
safe, and move one cell (`step * resolution / speed`) into a safe interval of the next; a wait that
is not a pivot also costs the stop and restart (`speed / accel`). It holds a cell from the moment it
starts moving into it until it has arrived in the next, so a move needs both cells safe throughout.
The heuristic is the exact distance to the goal over cells (search_core's distance field) at cruise
speed plus the least the turns still needed cost (turn_cost.py's bound): admissible and consistent,
so each leg is the fastest. On the last goal it must arrive in a safe interval that never ends: it
stays there.

Example (a corridor of 5 cells, the middle one held from 0.5 s to 3 s by someone else: the rover, at
1 m/s and 1 m/s/s, waits 2 s in the cell before it and takes 1 s more to stop and go again):
    >>> from rover_planner.planning.moves import neighbourhood
    >>> free = np.ones((1, 5), dtype=bool)
    >>> search = SafeIntervalSearch(free, neighbourhood(4), VehicleSettings(speed_m_s=1.0), 1.0, 90.0)
    >>> held = Reservations(5)
    >>> held.add(np.array([2]), 0.5, 3.0)
    >>> route = search.plan((0, 0), [(4, 0)], held)
    >>> route.cells.tolist(), route.arrive_s.tolist(), round(route.waits_s, 2)
    ([[0, 0], [1, 0], [2, 0], [3, 0], [4, 0]], [0.0, 1.0, 5.0, 6.0, 7.0], 2.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from rover_planner.planning.moves import Neighbourhood, angle_between, neighbourhood
from rover_planner.planning.planner import pivot_model
from rover_planner.planning.search_core import SearchWorkspace
from rover_planner.planning.settings import VehicleSettings
from rover_planner.planning.turn_cost import TurnCosts

EPS = 1e-9
MAX_EXPANDED = 200_000  # per search: one that runs longer counts as finding no route
_OK, _FULL, _LIMIT = 0, 1, 2  # how a leg's kernel ended: done, out of room for states, out of expansions


@dataclass
class Route:
    """A rover's route in time: at `cells[i]` from `arrive_s[i]` until `leave_s[i]` (then moving to cell i+1).

    Attributes:
        cells (int[N, 2]): the cells (x, y), start first.
        arrive_s (float[N]): when its centre reaches each cell (0 at the start).
        leave_s (float[N]): when it starts the move out of each cell (inf at the last).
        waits_s (float): seconds it waits for others (beyond turning).
        expanded (int): states the search expanded.
    """

    cells: np.ndarray
    arrive_s: np.ndarray
    leave_s: np.ndarray
    waits_s: float
    expanded: int

    @property
    def travel_s(self) -> float:
        """When it reaches its last goal."""
        return float(self.arrive_s[-1])


class Reservations:
    """What others hold, cell by cell (flat index y * width + x): added in bulk, turned into every cell's safe
    intervals when a search asks.

    Parameters:
        n_cells (int): the map's width x height.
    """

    def __init__(self, n_cells: int) -> None:
        self.n_cells = n_cells
        self._chunks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._safe: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def add(self, cells: np.ndarray, t0: float | np.ndarray, t1: float | np.ndarray) -> None:
        """`cells` held from `t0` until `t1` (inf: for ever); times one for all, or one per cell."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1)
        self._chunks.append((cells, np.broadcast_to(np.asarray(t0, dtype=float), cells.shape),
                             np.broadcast_to(np.asarray(t1, dtype=float), cells.shape)))
        self._safe = None

    def extend(self, other: Reservations) -> None:
        """Everything `other` holds, too."""
        self._chunks.extend(other._chunks)
        self._safe = None

    def _sorted(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not self._chunks:
            return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)
        cells, t0, t1 = (np.concatenate([chunk[i] for chunk in self._chunks]) for i in range(3))
        order = np.lexsort((t0, cells))
        return cells[order], t0[order], t1[order]

    def compact(self) -> Reservations:
        """The same holds with each cell's overlapping intervals merged into one (fewer to sort later)."""
        out = Reservations(self.n_cells)
        out._chunks.append(_merged(*self._sorted()))
        return out

    def safe(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every cell's safe intervals: cell c's are [start[i], end[i]) for i in range(off[c], off[c + 1])."""
        if self._safe is None:
            self._safe = _safe_intervals(self.n_cells, *self._sorted())
        return self._safe


@njit(cache=True)
def _merged(cells: np.ndarray, t0: np.ndarray, t1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Held intervals sorted by cell, then start, with each cell's overlapping ones merged."""
    n = 0
    oc, o0, o1 = np.empty_like(cells), np.empty_like(t0), np.empty_like(t1)
    for i in range(len(cells)):
        if n > 0 and oc[n - 1] == cells[i] and t0[i] <= o1[n - 1] + EPS:
            o1[n - 1] = max(o1[n - 1], t1[i])
        else:
            oc[n], o0[n], o1[n] = cells[i], t0[i], t1[i]
            n += 1
    return oc[:n], o0[:n], o1[:n]


@njit(cache=True)
def _safe_intervals(n_cells: int, cells: np.ndarray, t0: np.ndarray,
                    t1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The complement of the held intervals (sorted by cell, then start) per cell, as CSR arrays."""
    off = np.empty(n_cells + 1, dtype=np.int64)
    start = np.empty(n_cells + len(cells))
    end = np.empty(n_cells + len(cells))
    n = 0
    i = 0
    for c in range(n_cells):
        off[c] = n
        t = 0.0
        while i < len(cells) and cells[i] == c:
            if t0[i] > t + EPS:
                start[n] = t
                end[n] = t0[i]
                n += 1
            t = max(t, t1[i])
            i += 1
        if t < np.inf:
            start[n] = t
            end[n] = np.inf
            n += 1
    off[n_cells] = n
    return off, start[:n], end[:n]


@njit(cache=True, inline="always")
def _less(hf: np.ndarray, hs: np.ndarray, a: int, b: int) -> bool:
    return hf[a] < hf[b] or (hf[a] == hf[b] and hs[a] < hs[b])


@njit(cache=True, inline="always")
def _heap_push(hf: np.ndarray, hs: np.ndarray, n: int, f: float, s: int) -> int:
    i = n
    hf[i] = f
    hs[i] = s
    while i > 0:
        p = (i - 1) // 2
        if not _less(hf, hs, i, p):
            break
        hf[i], hf[p] = hf[p], hf[i]
        hs[i], hs[p] = hs[p], hs[i]
        i = p
    return n + 1


@njit(cache=True, inline="always")
def _heap_pop(hf: np.ndarray, hs: np.ndarray, n: int) -> tuple[float, int, int]:
    f, s = hf[0], hs[0]
    n -= 1
    hf[0], hs[0] = hf[n], hs[n]
    i = 0
    while True:
        a, b, m = 2 * i + 1, 2 * i + 2, i
        if a < n and _less(hf, hs, a, m):
            m = a
        if b < n and _less(hf, hs, b, m):
            m = b
        if m == i:
            break
        hf[i], hf[m] = hf[m], hf[i]
        hs[i], hs[m] = hs[m], hs[i]
        i = m
    return f, s, n


@njit(cache=True)
def _leg(free: np.ndarray, w: int, h: int, dx: np.ndarray, dy: np.ndarray, move: np.ndarray, turn: np.ndarray,
         pivot: np.ndarray, first: np.ndarray, restart: float, heur: np.ndarray, off: np.ndarray, ivs: np.ndarray,
         ive: np.ndarray, seeds: np.ndarray, goal: int, final: bool, max_expanded: int,
         st_c: np.ndarray, st_k: np.ndarray, st_t: np.ndarray, st_dep: np.ndarray, st_par: np.ndarray,
         st_wait: np.ndarray, st_iv: np.ndarray, n_states: int,
         found: np.ndarray) -> tuple[int, int, int, int]:
    """One leg of SIPP to `goal` (see the module); states appended from `n_states` on. `seeds` rows: (time,
    cell, heading (K: the start's), parent state). Returns (states, found, expanded, _OK | _FULL | _LIMIT);
    `found` gets the goal states: the earliest, then one per heading arriving within a pivot of it."""
    n_k = len(dx)
    best = np.full(len(ivs) * (n_k + 1), np.inf)
    cap = len(st_c)
    hf = np.empty(cap)
    hs = np.empty(cap, dtype=np.int64)
    hn = 0
    for r in range(seeds.shape[0]):
        t, c, k, parent = seeds[r, 0], int(seeds[r, 1]), int(seeds[r, 2]), int(seeds[r, 3])
        for j in range(off[c], off[c + 1]):
            if ivs[j] - EPS <= t < ive[j] and heur[k, c] < np.inf:
                if n_states >= cap:
                    return n_states, 0, 0, _FULL
                st_c[n_states], st_k[n_states], st_t[n_states], st_dep[n_states] = c, k, t, t
                st_par[n_states], st_wait[n_states], st_iv[n_states] = parent, 0.0, j
                best[j * (n_k + 1) + k] = t
                hn = _heap_push(hf, hs, hn, t + heur[k, c], n_states)
                n_states += 1
    n_found = 0
    seen = np.zeros(n_k + 1, dtype=np.bool_)
    slack = turn.max()
    expanded = 0
    while hn > 0:
        f, s, hn = _heap_pop(hf, hs, hn)
        c, k, t, j = st_c[s], st_k[s], st_t[s], st_iv[s]
        if best[j * (n_k + 1) + k] < t - EPS:
            continue  # a stale entry: an earlier arrival in this state was pushed since
        if n_found > 0 and f > st_t[found[0]] + slack:
            break
        end = ive[j]
        if c == goal and (not final or end == np.inf):
            if not seen[k]:
                seen[k] = True
                found[n_found] = s
                n_found += 1
            if final:
                break
            continue
        expanded += 1
        if expanded > max_expanded:
            return n_states, 0, expanded, _LIMIT
        x, y = c % w, c // w
        for d in range(n_k):
            nx, ny = x + dx[d], y + dy[d]
            if nx < 0 or nx >= w or ny < 0 or ny >= h or not free[ny * w + nx]:
                continue
            if dx[d] != 0 and dy[d] != 0 and not (free[y * w + nx] and free[ny * w + x]):
                continue
            c2 = ny * w + nx
            h2 = heur[d, c2]
            if h2 == np.inf:
                continue
            ready = t + (first[d] if k == n_k else turn[k, d])
            stops = k == n_k or pivot[k, d]
            for j2 in range(off[c2], off[c2 + 1]):
                s2, e2 = ivs[j2], ive[j2]
                if e2 <= ready or s2 >= end:
                    continue
                dep = max(ready, s2)
                arrive = dep + move[d] + (restart if dep > ready + EPS and not stops else 0.0)
                if arrive > end + EPS or arrive >= e2:
                    continue
                key = j2 * (n_k + 1) + d
                if arrive < best[key] - EPS:
                    best[key] = arrive
                    if n_states >= cap:
                        return n_states, 0, expanded, _FULL
                    st_c[n_states], st_k[n_states], st_t[n_states], st_dep[n_states] = c2, d, arrive, dep
                    st_par[n_states], st_wait[n_states], st_iv[n_states] = s, dep - ready, j2
                    hn = _heap_push(hf, hs, hn, arrive + h2, n_states)
                    n_states += 1
    return n_states, n_found, expanded, _OK


class SafeIntervalSearch:
    """SIPP for one rover over its free cells (kept across its searches: heuristics per goal).

    Parameters:
        free (bool[H, W]): where the rover's centre may be (the map inflated by its radius).
        moves (Neighbourhood): 4 or 8 neighbours; 8-connected moves never cut a blocked corner.
        vehicle (VehicleSettings): its speed, acceleration and pivots (turn_cost.PivotModel).
        resolution (float): metres per cell.
        start_heading (float | None): its compass heading at the start; None: any, for nothing.
        max_expanded (int, MAX_EXPANDED): per search; more counts as no route.
    """

    def __init__(self, free: np.ndarray, moves: Neighbourhood, vehicle: VehicleSettings, resolution: float,
                 start_heading: float | None, max_expanded: int = MAX_EXPANDED) -> None:
        self.free = np.ascontiguousarray(free, dtype=np.bool_)
        self.h, self.w = free.shape
        self.moves = moves
        model = pivot_model(vehicle)
        self.move = moves.step * resolution / vehicle.speed_m_s
        self.turn = np.asarray(model.lost_s(moves.turn_deg), dtype=float)
        self.pivot = np.asarray(model.pivots(moves.turn_deg), dtype=np.bool_)
        self.first = (np.zeros(moves.connectivity) if start_heading is None else
                      np.asarray(model.start_s(angle_between(start_heading, moves.compass)), dtype=float))
        self.restart = vehicle.speed_m_s / vehicle.accel_m_s2
        per_cell_s = float(self.move[0])  # seconds per cell straight: TurnCosts' cells to seconds
        self.turn_bound_s = TurnCosts.travel_time(moves, model, resolution).bound * per_cell_s
        self.max_expanded = max_expanded
        self.expanded = 0
        self._workspace = SearchWorkspace(~self.free, moves, 1)
        self._heuristics: dict[tuple[int, int], np.ndarray] = {}
        self._capacity = 1 << 14

    def heuristic(self, goal: tuple[int, int]) -> np.ndarray:
        """Seconds to `goal` at least, per heading entered in (row K: the start's) and flat cell: the distance
        over cells at cruise speed plus the turns' bound; inf where the goal cannot be reached."""
        got = self._heuristics.get(goal)
        if got is None:
            dist = self._workspace.distance_field(goal).dist.reshape(self.h + 2, self.w + 2)[1:-1, 1:-1]
            ys, xs = np.mgrid[0:self.h, 0:self.w]
            dx, dy = goal[0] - xs, goal[1] - ys
            cls = ((np.sign(dx) + 1) * 3 + (np.sign(dy) + 1)) * 3 + (np.sign(np.abs(dx) - np.abs(dy)) + 1)
            turns = np.concatenate([self.turn_bound_s[:, cls], np.zeros((1, self.h, self.w))])
            got = np.ascontiguousarray((turns + dist * float(self.move[0])).reshape(len(turns), -1))
            self._heuristics[goal] = got
        return got

    def plan(self, start: tuple[int, int], goals: list[tuple[int, int]], held: Reservations) -> Route | None:
        """The fastest route from `start` at time 0 through `goals` in order (staying on the last) around what
        `held` holds; None if there is none (or none within `max_expanded` per leg)."""
        off, ivs, ive = held.safe()
        n_k = self.moves.connectivity
        while True:
            cap = self._capacity
            states = (np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.int64), np.empty(cap), np.empty(cap),
                      np.empty(cap, dtype=np.int64), np.empty(cap), np.empty(cap, dtype=np.int64))
            seeds = np.array([[0.0, start[1] * self.w + start[0], n_k, -1]])
            n_states, self.expanded, status, last = 0, 0, _OK, -1
            for i, goal in enumerate(goals):
                found = np.empty(n_k + 1, dtype=np.int64)
                n_states, n_found, expanded, status = _leg(
                    self.free.reshape(-1), self.w, self.h, self.moves.dx, self.moves.dy, self.move, self.turn,
                    self.pivot, self.first, self.restart, self.heuristic(goal), off, ivs, ive, seeds,
                    goal[1] * self.w + goal[0], i == len(goals) - 1, self.max_expanded, *states, n_states, found)
                self.expanded += expanded
                if status != _OK or n_found == 0:
                    break
                picked = found[:n_found]
                seeds = np.stack([states[2][picked], states[0][picked], states[1][picked], picked], axis=1).astype(
                    float)
                last = int(picked[0])
            if status != _FULL:
                break
            self._capacity *= 4  # out of room: again with more (the states of one rover's search)
        if status != _OK or last < 0 or n_found == 0:
            return None
        return self._route(states, last)

    def _route(self, states: tuple[np.ndarray, ...], last: int) -> Route:
        st_c, _, st_t, st_dep, st_par, st_wait, _ = states
        chain = []
        s = last
        while s >= 0:
            chain.append(s)
            s = int(st_par[s])
        chain.reverse()
        cells: list[int] = []
        arrive: list[float] = []
        leave: list[float] = []
        for s in chain:
            if cells and int(st_c[s]) == cells[-1]:
                continue  # a seed of the next leg, where the last one ended
            if leave:
                leave[-1] = float(st_dep[s])
            cells.append(int(st_c[s]))
            arrive.append(float(st_t[s]))
            leave.append(math.inf)
        xy = np.array([[c % self.w, c // self.w] for c in cells], dtype=np.int64).reshape(-1, 2)
        return Route(xy, np.array(arrive), np.array(leave), float(sum(st_wait[s] for s in chain)), self.expanded)


def warm_up() -> None:
    """Load the compiled kernels (compiling once if needed) with a tiny search, so that a fleet's planning
    time is planning alone. Only fleets use them: the single rover's start-up does not pay for this."""
    held = Reservations(9)
    held.add(np.array([4]), 0.5, 1.0)
    free = np.ones((3, 3), dtype=bool)
    SafeIntervalSearch(free, neighbourhood(4), VehicleSettings(), 1.0, None).plan((0, 0), [(2, 2)], held.compact())
