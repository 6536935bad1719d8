"""The compiled best-first search shared by `astar` and `amended`.

One kernel, two state spaces: with ``n_headings == 1`` a state is a cell and the
search is classic A*; with ``n_headings == K`` a state is (cell, heading) and
each move also pays the turn term, which is what the Amended A* pages build on.
Everything is flat numpy arrays so numba can compile it (``cache=True`` keeps the
machine code between runs): a float64 g and one flag byte per state (closed bit and
parent code) over a grid padded with a blocked border, so moves need no bounds
checks. The open list is a radix heap (Ahuja et al. 1990) keyed on the bit pattern
of f: A* with a consistent heuristic pops f in non-decreasing order, which is all a
radix heap needs, and for non-negative doubles the bit patterns order exactly as the
values do, so the search stays exact. Entries with equal f come out last-in first-out,
which breaks ties towards the deeper node for free. The Python driver enforces the
time and expansion limits by running the kernel in bounded slices, and grows the
buffers when they fill.

Example:
    >>> import numpy as np
    >>> from rover_planner.planning.moves import neighbourhood
    >>> ws = SearchWorkspace(np.zeros((3, 3), dtype=bool), neighbourhood(4), n_headings=1)
    >>> r = ws.run((0, 0), (2, 2), turns=None, start_g=np.zeros(1), h_kind=H_MANHATTAN)
    >>> r.cost, len(r.cells)
    (4.0, 5)
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

# LLVM's ctlz intrinsic: the radix heap's bucket index in one instruction.
from numba.cpython.unsafe.numbers import leading_zeros as _clz

from rover_planner.common.errors import PlanningLimitError
from rover_planner.planning.moves import Neighbourhood
from rover_planner.planning.turn_cost import N_CLASSES, TurnCosts

H_EUCLIDEAN = 0
H_MANHATTAN = 1
H_OCTILE = 2

_FOUND = 0
_EXHAUSTED = 1
_BUDGET = 2
_FULL = 3  # the open list needs more room

# Per-state flag byte: the closed bit, and the parent code in the low nibble (the move
# that arrived, for A*; the parent's heading, for amended), 0x0F meaning "a start state".
_CLOSED = np.uint8(0x80)
_NO_PARENT = np.uint8(0x0F)

_SLICE_EXPANSIONS = 1 << 14  # a few milliseconds between limit checks
_SQRT2_MINUS_1 = 0.41421356237309515


@dataclass(frozen=True)
class SearchLimits:
    """Stop a search that takes too long, as Nav2's planners do."""

    max_planning_time_s: float = 30.0
    max_expansions: int = 50_000_000


@dataclass(frozen=True)
class SearchResult:
    """A found route: cells from start to goal, the headings moved in, and what it cost."""

    cells: np.ndarray  # int64[N, 2] of (x, y), start first
    cost: float  # in cells: length plus turn cost
    expanded: int
    elapsed_s: float
    start_heading: int = 0  # index of the heading the route left the start in
    # With collect_arrivals: the best route arriving in each heading k that can beat turning on the spot.
    arrivals: dict[int, SearchResult] = field(default_factory=dict)
    # A car-lattice route (car_lattice.py): the motion primitives it drives, in order; empty for a grid route.
    primitives: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


@njit(cache=True, inline="always")
def _h(nx: int, ny: int, heading: int, gx: int, gy: int, h_kind: int, turning: bool, h_turn: np.ndarray) -> float:
    ox = gx - nx
    oy = gy - ny
    adx = abs(ox)
    ady = abs(oy)
    if h_kind == H_MANHATTAN:
        h = float(adx + ady)
    elif h_kind == H_OCTILE:
        h = max(adx, ady) + _SQRT2_MINUS_1 * min(adx, ady)
    else:
        h = np.sqrt(float(adx * adx + ady * ady))
    if turning:
        sx = (ox > 0) - (ox < 0)
        sy = (oy > 0) - (oy < 0)
        sc = (adx > ady) - (adx < ady)
        h += h_turn[heading, ((sx + 1) * 3 + (sy + 1)) * 3 + (sc + 1)]
    return h


@njit(cache=True, inline="always")
def _bucket(key: np.uint64, last: np.uint64) -> int:
    x = key ^ last
    return 0 if x == 0 else 64 - _clz(x)


@njit(cache=True, inline="always")
def _push(rk: np.ndarray, rs: np.ndarray, rn: np.ndarray, heads: np.ndarray,
          free: int, used: int, last: np.uint64, f: float, s: int) -> tuple[int, int]:
    key = np.float64(f).view(np.uint64)
    if key < last:  # rounding may put a child an ulp below its parent's f
        key = last
    e = free
    if e >= 0:
        free = rn[e]
    else:
        e = used
        used += 1
    rk[e] = key
    rs[e] = s
    b = _bucket(key, last)
    rn[e] = heads[b]
    heads[b] = e
    return free, used


@njit(cache=True, inline="always")
def _refill(rk: np.ndarray, rn: np.ndarray, heads: np.ndarray) -> np.uint64:
    """Bucket 0 is empty: move the smallest non-empty bucket down around its minimum key."""
    i = 1
    while heads[i] < 0:
        i += 1
    e = heads[i]
    low = rk[e]
    e = rn[e]
    while e >= 0:
        if rk[e] < low:
            low = rk[e]
        e = rn[e]
    e = heads[i]
    heads[i] = -1
    while e >= 0:
        nxt = rn[e]
        b = _bucket(rk[e], low)
        rn[e] = heads[b]
        heads[b] = e
        e = nxt
    return low


@njit(cache=True, inline="always")
def _pop(rk: np.ndarray, rs: np.ndarray, rn: np.ndarray, heads: np.ndarray, free: int,
         last: np.uint64) -> tuple[int, int, np.uint64]:
    """Take the open list's first entry (refilling bucket 0 when empty): its state, the entry (its key is
    rk[entry], and it is the free list's new head) and the heap's new minimum."""
    if heads[0] < 0:
        last = _refill(rk, rn, heads)
    e = heads[0]
    heads[0] = rn[e]
    s = rs[e]
    rn[e] = free
    return s, e, last


@njit(cache=True)
def _expand(
    blocked: np.ndarray, cell_cost: np.ndarray, row: int, shift: int, off: np.ndarray, dx: np.ndarray,
    dy: np.ndarray, edge: np.ndarray, dom: np.ndarray, turn_h: bool, goal: int, h_kind: int, h_turn: np.ndarray,
    learned: np.ndarray, g: np.ndarray, flags: np.ndarray, touched: np.ndarray, n_touched: int,
    rk: np.ndarray, rs: np.ndarray, rn: np.ndarray, heads: np.ndarray, queue: np.ndarray, budget: int,
    collect_f: float,
) -> tuple[int, int, int, int]:
    n_moves = off.shape[0]
    turning = shift > 0
    mask = (1 << shift) - 1
    learning = learned.shape[0] > 0
    costly = cell_cost.shape[0] > 0
    # Adaptive A* learns h = C - g from every closed state, which needs each closed g to be
    # optimal; a dominated state may be closed with a worse g, so learning searches keep them.
    pruning = turning and not learning
    gy = goal // row
    gx = goal - gy * row
    free, used, size, last = queue[0], queue[1], queue[2], np.uint64(queue[3])
    collecting = collect_f >= 0.0
    collect_key = np.float64(max(collect_f, 0.0)).view(np.uint64)
    status, found, expanded = _EXHAUSTED, -1, 0
    while size > 0:
        if expanded >= budget:
            status = _BUDGET
            break
        if used + n_moves > rk.shape[0]:
            status = _FULL
            break
        s, free, last = _pop(rk, rs, rn, heads, free, last)
        size -= 1
        if flags[s] & _CLOSED:
            continue
        if collecting and rk[free] >= collect_key:
            # Collecting arrival headings: every later arrival costs more than turning on the spot.
            status = _FOUND
            break
        flags[s] |= _CLOSED
        expanded += 1
        cell = s >> shift
        if cell == goal and not collecting:
            status, found = _FOUND, s
            break
        k = s & mask
        gs = g[s]
        y = cell // row
        x = cell - y * row
        # A start state has already paid for facing k (start_g): it leaves in k, or the turn to
        # another heading would be priced as two changes where the rover makes one.
        leaves_in_k = turning and (flags[s] & _NO_PARENT) == _NO_PARENT
        for d in range(n_moves):
            if leaves_in_k and d != k:
                continue
            cost = edge[k, d]
            if cost == np.inf:  # reversing onto the previous cell is never better than turning there
                continue
            nc = cell + off[d]
            if blocked[nc]:
                continue
            # Moving AI rule: a diagonal may not cut the corner of a blocked cell.
            if d & 1 and n_moves == 8 and (blocked[cell + off[d - 1]] or blocked[cell + off[(d + 1) & 7]]):
                continue
            nk = d if turning else 0
            ns = (nc << shift) + nk
            if flags[ns] & _CLOSED:
                continue
            ng = gs + cost
            if costly:
                ng += cell_cost[nc]
            old = g[ns]
            if pruning and ng < old:
                # Dominance: if the rover can already be in this cell facing k2 for no more than
                # ng minus what any next move costs more from k2 than from nk (dom[k2, nk]), every
                # route on from (nc, nk) is matched from (nc, k2); pruning it keeps the search
                # exact and cuts the states it expands.
                base = nc << shift
                for k2 in range(n_moves):
                    # (A start state leaves in its own heading only, so it matches nothing else.)
                    if k2 != nk and g[base + k2] + dom[k2, nk] <= ng and flags[base + k2] & _NO_PARENT != _NO_PARENT:
                        ng = np.inf
                        break
            if ng < old:
                if old == np.inf and n_touched < touched.shape[0]:
                    # Past the list's end the search is big enough that resetting everything is cheaper.
                    touched[n_touched] = ns
                    n_touched += 1
                g[ns] = ng
                # Amended: the parent is one move back along heading nk; store its heading.
                flags[ns] = k if turning else d
                h = _h(x + dx[d], y + dy[d], nk, gx, gy, h_kind, turn_h, h_turn)
                if learning and learned[ns] > h:
                    h = learned[ns]
                free, used = _push(rk, rs, rn, heads, free, used, last, ng + h, ns)
                size += 1
    queue[0], queue[1], queue[2], queue[3] = free, used, size, np.int64(last)
    return status, found, expanded, n_touched


@njit(cache=True, inline="always")
def _parent(s: int, flags: np.ndarray, shift: int, off: np.ndarray) -> int:
    cell = s >> shift
    code = np.int64(flags[s] & _NO_PARENT)
    move = s & ((1 << shift) - 1) if shift > 0 else code
    return ((cell - off[move]) << shift) + (code if shift > 0 else 0)


@njit(cache=True)
def _trace(found: int, flags: np.ndarray, shift: int, off: np.ndarray, row: int) -> tuple[np.ndarray, int]:
    """Cells (x, y) from the start to state `found`, and the start state it began in."""
    n = 1
    s = found
    while flags[s] & _NO_PARENT != _NO_PARENT:
        s = _parent(s, flags, shift, off)
        n += 1
    out = np.empty((n, 2), dtype=np.int64)
    s = found
    for i in range(n - 1, -1, -1):
        cell = s >> shift
        out[i, 1] = cell // row - 1  # the padded grid's border is row and column 0
        out[i, 0] = cell - (out[i, 1] + 1) * row - 1
        if i > 0:
            s = _parent(s, flags, shift, off)
    return out, s


@njit(cache=True)
def _seed(s0: int, start_g: np.ndarray, ox: int, oy: int, h_kind: int, turn_h: bool, h_turn: np.ndarray,
          learned: np.ndarray, g: np.ndarray, flags: np.ndarray, touched: np.ndarray, rk: np.ndarray,
          rs: np.ndarray, rn: np.ndarray, heads: np.ndarray, queue: np.ndarray) -> int:
    """Empty the open list and put the start states in it; returns how many were touched."""
    heads[:] = -1
    free, used = -1, 0
    n = 0
    for k in range(start_g.shape[0]):
        if start_g[k] < np.inf:
            s = s0 + k
            h = _h(ox, oy, k, 0, 0, h_kind, turn_h, h_turn)
            if learned.shape[0] > 0 and learned[s] > h:
                h = learned[s]
            g[s] = start_g[k]
            flags[s] = _NO_PARENT
            touched[n] = s
            n += 1
            free, used = _push(rk, rs, rn, heads, free, used, np.uint64(0), start_g[k] + h, s)
    queue[0], queue[1], queue[2], queue[3] = free, used, n, 0
    return n


@njit(cache=True)
def _finish(found: int, learn: bool, learned: np.ndarray, g: np.ndarray, flags: np.ndarray,
            touched: np.ndarray, n_touched: int) -> None:
    """Learn h = C - g for every expanded state (Adaptive A*), then reset what the search touched."""
    everything = n_touched >= touched.shape[0]
    n = g.shape[0] if everything else n_touched
    if learn and found >= 0:
        total = g[found]
        for i in range(n):
            s = i if everything else touched[i]
            if flags[s] & _CLOSED:
                h = total - g[s]
                if h > learned[s]:
                    learned[s] = h
    if everything:
        g[:] = np.inf
        flags[:] = 0
        return
    for i in range(n_touched):
        s = touched[i]
        g[s] = np.inf
        flags[s] = 0


def free_region_size(blocked: np.ndarray, cell: tuple[int, int], diagonal: bool) -> int:
    """Number of free cells of `blocked[y, x]` connected to `cell` (4- or 8-connected)."""
    height, width = blocked.shape
    flat = np.ascontiguousarray(blocked, dtype=np.uint8).reshape(-1)
    return int(_region_size(flat, width, height, cell[1] * width + cell[0], diagonal))


@njit(cache=True)
def _region_size(blocked: np.ndarray, width: int, height: int, start: int, diagonal: bool) -> int:
    seen = np.zeros(blocked.shape[0], dtype=np.uint8)
    queue = np.empty(blocked.shape[0], dtype=np.int64)
    queue[0] = start
    seen[start] = 1
    head, tail = 0, 1
    while head < tail:
        c = queue[head]
        head += 1
        x = c % width
        y = c // width
        for ox in range(-1, 2):
            for oy in range(-1, 2):
                if (ox == 0 and oy == 0) or (not diagonal and ox != 0 and oy != 0):
                    continue
                nx = x + ox
                ny = y + oy
                if nx < 0 or ny < 0 or nx >= width or ny >= height:
                    continue
                n = ny * width + nx
                if seen[n] or blocked[n]:
                    continue
                if ox != 0 and oy != 0 and (blocked[y * width + nx] or blocked[ny * width + x]):
                    continue
                seen[n] = 1
                queue[tail] = n
                tail += 1
    return tail


def is_cached(kernel: Any) -> bool:
    """Whether numba's on-disk cache already holds `kernel` (an njit(cache=True) function; else its
    first call compiles)."""
    try:
        return Path(kernel._cache._cache_file._index_path).is_file()
    except AttributeError:  # a numba without this cache layout: assume compiled, say nothing
        return True


def core_is_compiled() -> bool:
    """Whether the search kernel is in numba's on-disk cache."""
    return is_cached(_expand)


class SearchWorkspace:
    """Buffers for repeated searches on one map: 9.25 bytes per state, plus the open list.

    `g` (float64) and a flag byte per state are allocated once; after each search only
    the states it touched are reset, so a short query on a large map costs what it
    explores, not the map's size. With `learn=True` the workspace also keeps Adaptive
    A*'s learned heuristic (8 more bytes per state): after each search towards the same
    goal, every expanded state s gets h(s) = C - g(s), which stays admissible and
    consistent while obstacles are only added, so replanning expands far fewer states.
    (Learning searches do without the heading-dominance pruning, whose closed states
    may carry a g that is not optimal.)

    `cell_cost[y, x]` (optional, >= 0, in cells of driving) is paid on entering a cell, on top
    of the move: the soft clearance margin (grid.margin_cost). Every heuristic stays admissible,
    since it only adds, and dominance stays exact, since every heading entering a cell pays it.
    """

    def __init__(self, blocked: np.ndarray, moves: Neighbourhood, n_headings: int, learn: bool = False,
                 cell_cost: np.ndarray | None = None) -> None:
        if n_headings not in (1, moves.connectivity):
            raise ValueError(f"n_headings must be 1 or {moves.connectivity}, not {n_headings}")
        self.moves = moves
        self._allocate(blocked, 1, n_headings, learn, cell_cost)
        self.off = (moves.dy * self.row + moves.dx).astype(np.int64)
        self._cost_tables: dict[int, tuple[TurnCosts | None, np.ndarray, np.ndarray, np.ndarray]] = {}

    def _allocate(self, blocked: np.ndarray, pad: int, n_headings: int, learn: bool,
                  cell_cost: np.ndarray | None) -> None:
        """The grid padded with `pad` blocked cells on every side (as far as one move reaches, so that moves
        need no bounds checks), per-cell costs, and the per-state buffers."""
        self.height, self.width = blocked.shape
        self.pad = pad
        self.row = self.width + 2 * pad
        padded = np.ones((self.height + 2 * pad, self.row), dtype=np.uint8)
        padded[pad:-pad, pad:-pad] = blocked
        self.blocked = padded.reshape(-1)
        self.cell_cost = np.zeros(0)
        if cell_cost is not None and cell_cost.any():
            costs = np.zeros(padded.shape)
            costs[pad:-pad, pad:-pad] = cell_cost
            self.cell_cost = costs.reshape(-1)
        self.shift = int(n_headings).bit_length() - 1
        self.n_headings = n_headings
        n_states = self.blocked.shape[0] * n_headings
        index = np.int32 if n_states < 2**31 else np.int64
        self.g = np.full(n_states, np.inf)
        self.flags = np.zeros(n_states, dtype=np.uint8)
        capacity = max(1024, min(n_states, 1 << 16))
        self.rk = np.empty(capacity, dtype=np.uint64)
        self.rs = np.empty(capacity, dtype=index)
        self.rn = np.empty(capacity, dtype=index)
        self.heads = np.full(65, -1, dtype=np.int64)
        self.queue = np.zeros(4, dtype=np.int64)
        # States a search set g for, so the next one resets only those: up to 1/16 of all.
        self.touched = np.empty(max(1024, n_states // 16), dtype=index)
        self.learned = np.zeros(n_states if learn else 0)
        self.learned_goal: tuple[int, int] | None = None

    def cell_index(self, x: int, y: int) -> int:
        """Index of cell (x, y) in the padded grid."""
        return (y + self.pad) * self.row + x + self.pad

    def block(self, cells: np.ndarray) -> None:
        """Mark (N, 2) cells (x, y) blocked; the learned heuristic stays valid."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        self.blocked[(cells[:, 1] + self.pad) * self.row + cells[:, 0] + self.pad] = 1

    def _grow(self) -> None:
        self.rk, self.rs, self.rn = (np.concatenate([a, np.empty_like(a)]) for a in (self.rk, self.rs, self.rn))

    def run(
        self,
        start: tuple[int, int],
        goal: tuple[int, int],
        *,
        turns: TurnCosts | None,
        start_g: np.ndarray,
        h_kind: int,
        limits: SearchLimits = SearchLimits(),
        collect_arrivals: float | None = None,
    ) -> SearchResult | None:
        """A* from `start` to `goal`; None when unreachable. Costs in cells.

        `turns` prices heading changes (None: they are free, as for classic A* over cells);
        `start_g[k]` is the cost already paid to face heading k at the start (inf: not
        allowed). With `collect_arrivals = U` the search goes on after the first
        arrival until f reaches its cost + U, and reports the best route arriving in
        each heading (for tours, where the next leg depends on it). Raises
        PlanningLimitError when `limits` are exceeded.
        """
        edge, dom, h_turn = self._costs(turns)
        turn_h = bool(h_turn.any())
        m, goal_cell = self.moves, self.cell_index(*goal)

        def expand(budget: int, collect_f: float, n_touched: int) -> tuple[int, int, int, int]:
            return _expand(
                self.blocked, self.cell_cost, self.row, self.shift, self.off, m.dx, m.dy, edge, dom, turn_h,
                goal_cell, h_kind, h_turn, self.learned, self.g, self.flags, self.touched, n_touched, self.rk,
                self.rs, self.rn, self.heads, self.queue, budget, collect_f,
            )

        return self._search(start, goal, start_g, h_kind, h_turn, expand, limits, collect_arrivals)

    def _search(
        self,
        start: tuple[int, int],
        goal: tuple[int, int],
        start_g: np.ndarray,
        h_kind: int,
        h_turn: np.ndarray,
        expand: Callable[[int, float, int], tuple[int, int, int, int]],
        limits: SearchLimits,
        collect_arrivals: float | None,
    ) -> SearchResult | None:
        """Seed the start states and run `expand(budget, collect_f, n_touched)` (a kernel over this
        workspace's buffers, returning status, found state, expansions and states touched) in slices
        until it finds the goal, runs dry or exceeds `limits`; grows the open list when it fills."""
        t0 = time.perf_counter()
        if tuple(start) == tuple(goal):
            # Already there: no move, so no rotation to pay either.
            return SearchResult(np.array([start], dtype=np.int64), 0.0, 0, time.perf_counter() - t0)
        learn = self.learned.shape[0] > 0
        if learn and self.learned_goal != tuple(goal):
            self.learned[:] = 0.0  # learned distances are to one goal only
            self.learned_goal = tuple(goal)
        nh = self.n_headings
        s0 = self.cell_index(*start) * nh
        goal_cell = self.cell_index(*goal)
        turn_h = bool(h_turn.any())
        n_touched = _seed(s0, start_g, start[0] - goal[0], start[1] - goal[1], h_kind, turn_h, h_turn,
                          self.learned, self.g, self.flags, self.touched, self.rk, self.rs, self.rn, self.heads,
                          self.queue)
        expanded, found, collect_f = 0, -1, -1.0
        try:
            while True:
                budget = min(_SLICE_EXPANSIONS, limits.max_expansions - expanded)
                status, hit, n, n_touched = expand(budget, collect_f, n_touched)
                expanded += n
                if status == _FOUND and collect_f < 0.0:
                    found = hit
                    if collect_arrivals is not None and nh > 1:
                        # Go on: arriving in another heading may make the next leg cheaper.
                        collect_f = float(self.g[found]) + collect_arrivals
                        continue
                if status == _FOUND or (status == _EXHAUSTED and found >= 0):
                    return self._result(found, expanded, t0, goal_cell if collect_f >= 0.0 else -1)
                if status == _EXHAUSTED:
                    return None
                if status == _FULL:
                    self._grow()
                if expanded >= limits.max_expansions:
                    raise PlanningLimitError(
                        f"search stopped after max_expansions = {limits.max_expansions} expansions"
                    )
                if time.perf_counter() - t0 > limits.max_planning_time_s:
                    raise PlanningLimitError(
                        f"search stopped after max_planning_time_s = {limits.max_planning_time_s} s "
                        f"({expanded} expansions)"
                    )
        finally:
            _finish(found, learn, self.learned, self.g, self.flags, self.touched, n_touched)

    def _costs(self, turns: TurnCosts | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """edge[k, d], the cost of moving in heading d from a state facing k (inf: reversing);
        dom[k2, k], the most any next move costs more from k2 than from k (the dominance margin);
        and the turn lower bound in cells. Kept per TurnCosts."""
        key = id(turns)
        if key not in self._cost_tables:
            m = self.moves
            if self.n_headings == 1 or turns is None:
                edge = np.broadcast_to(m.step[None, :], (self.n_headings, m.connectivity)).copy()
                dom = np.zeros((self.n_headings, self.n_headings))
                bound = np.zeros((self.n_headings, N_CLASSES))
            else:
                edge = m.step[None, :] + turns.change
                dom = np.maximum((edge[:, None, :] - edge[None, :, :]).max(axis=2), 0.0)
                k = np.arange(m.connectivity)
                edge[k, (k + m.connectivity // 2) % m.connectivity] = np.inf
                bound = np.ascontiguousarray(turns.bound, dtype=float)
            self._cost_tables[key] = (turns, edge, dom, bound)
        return self._cost_tables[key][1:]

    def _route(self, state: int, expanded: int, t0: float) -> SearchResult:
        cells, first = _trace(state, self.flags, self.shift, self.off, self.row)
        mask = self.n_headings - 1
        return SearchResult(cells, float(self.g[state]), expanded, time.perf_counter() - t0, int(first & mask))

    def _result(self, found: int, expanded: int, t0: float, goal_cell: int) -> SearchResult:
        best = self._route(found, expanded, t0)
        if goal_cell < 0:
            return best
        arrivals = {}
        for k in range(self.n_headings):
            s = goal_cell * self.n_headings + k
            if self.flags[s] & _CLOSED:
                arrivals[k] = self._route(s, expanded, t0)
        return replace(best, arrivals=arrivals)
