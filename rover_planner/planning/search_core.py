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

Besides the geometric distances (Manhattan, octile, Euclidean) h can read a distance
field: exact distances to the goal over cells from one reverse Dijkstra (`distance_field`,
a quarter or an eighth of the states), plus the same turn bound. The two bound the two
additive parts of the cost (driving, turning), so their sum is admissible and
consistent; a search may switch to it part-way (`field_after`), re-keying its open list.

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
import weakref
from collections import deque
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
H_FIELD = 3  # the distance field: exact distances to the goal over cells (distance_field)

_FOUND = 0
_EXHAUSTED = 1
_BUDGET = 2
_FULL = 3  # the open list needs more room

# Per-state flag byte: the closed bit, and the parent code in the low nibble (the move
# that arrived, for A*; the parent's heading, for amended), 0x0F meaning "a start state".
_CLOSED = np.uint8(0x80)
_NO_PARENT = np.uint8(0x0F)

_SLICE_EXPANSIONS = 1 << 14  # a few milliseconds between limit checks
_H_NAMES = {H_EUCLIDEAN: "euclidean", H_MANHATTAN: "manhattan", H_OCTILE: "octile"}
_NO_FIELD = np.zeros(0)
_FIELD_CELL_COST_CAP = 64.0  # cells: see SearchWorkspace.distance_field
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
    # The distance heuristic the search used: "manhattan", "octile", "euclidean", "field" (the distance
    # field from the first expansion), e.g. "octile+field" (switched to it during the search), or
    # "none" (already at the goal).
    heuristic: str = ""
    field_s: float = 0.0  # of elapsed_s, the time spent computing the distance field (0 when reused)


@dataclass
class DistanceField:
    """Exact distances to one goal over cells, for the H_FIELD heuristic.

    `dist[c]` is the least length (plus entry costs) of a route from padded cell c to the goal by the
    search's moves, inf where none exists; `dead[c]` is 1 for blocked cells and cells that cannot
    reach the goal, and the search reads it instead of the blocked array, so it never pushes a
    state that cannot reach the goal. Obstacles added later (`block`) only lengthen routes, so the
    old distances stay an admissible and consistent lower bound: only `dead` needs updating.
    """

    goal: tuple[int, int]
    dist: np.ndarray  # float64 per padded cell
    dead: np.ndarray  # uint8 per padded cell
    reached: int  # cells the reverse search reached
    elapsed_s: float

    def block(self, cells: np.ndarray) -> None:
        """Mark padded cell indices blocked."""
        self.dead[cells] = 1


@njit(cache=True, inline="always")
def _h(nx: int, ny: int, heading: int, gx: int, gy: int, h_kind: int, turning: bool, h_turn: np.ndarray,
       field_h: float) -> float:
    ox = gx - nx
    oy = gy - ny
    adx = abs(ox)
    ady = abs(oy)
    if h_kind == H_FIELD:
        h = field_h
    elif h_kind == H_MANHATTAN:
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
    field: np.ndarray, learned: np.ndarray, g: np.ndarray, flags: np.ndarray, touched: np.ndarray, n_touched: int,
    rk: np.ndarray, rs: np.ndarray, rn: np.ndarray, heads: np.ndarray, queue: np.ndarray, budget: int,
    collect_f: float,
) -> tuple[int, int, int, int]:
    n_moves = off.shape[0]
    turning = shift > 0
    mask = (1 << shift) - 1
    learning = learned.shape[0] > 0
    costly = cell_cost.shape[0] > 0
    fielded = h_kind == H_FIELD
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
        if collecting and rk[free] > collect_key:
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
        for d in range(n_moves):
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
                    if k2 != nk and g[base + k2] + dom[k2, nk] <= ng:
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
                h = _h(x + dx[d], y + dy[d], nk, gx, gy, h_kind, turn_h, h_turn, field[nc] if fielded else 0.0)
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
    """Cells (x, y) from the first move out of the start to state `found`, and the state it began in."""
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
def _seed(start: int, start_g: np.ndarray, goal: int, row: int, shift: int, off: np.ndarray, dx: np.ndarray,
          dy: np.ndarray, step: np.ndarray, blocked: np.ndarray, cell_cost: np.ndarray, h_kind: int, turn_h: bool,
          h_turn: np.ndarray, learned: np.ndarray, g: np.ndarray, flags: np.ndarray, touched: np.ndarray,
          rk: np.ndarray, rs: np.ndarray, rn: np.ndarray, heads: np.ndarray, queue: np.ndarray) -> int:
    """Empty the open list and put in it the first move out of the start cell in every heading d it may
    leave in, having paid start_g[d] to face d; returns how many states were touched.

    The start itself is not a state: standing still, the rover turns straight to the heading it leaves
    in, and that turn is priced by start_g alone (a state there would let the search price it as two
    changes, which the travel-time cost makes cheaper than one); a route that comes back through the
    start cell later is then searched like any other.
    """
    heads[:] = -1
    free, used, n = -1, 0, 0
    n_moves = off.shape[0]
    turning = shift > 0
    y, gy = start // row, goal // row
    x, gx = start - y * row, goal - gy * row
    for d in range(n_moves):
        paid = start_g[d] if turning else start_g[0]
        nc = start + off[d]
        if paid == np.inf or blocked[nc]:
            continue
        if d & 1 and n_moves == 8 and (blocked[start + off[d - 1]] or blocked[start + off[(d + 1) & 7]]):
            continue
        ns = (nc << shift) + (d if turning else 0)
        cost = paid + step[d] + (cell_cost[nc] if cell_cost.shape[0] > 0 else 0.0)
        if cost >= g[ns]:
            continue
        if g[ns] == np.inf:
            touched[n] = ns
            n += 1
        g[ns] = cost
        flags[ns] = _NO_PARENT
        h = _h(x + dx[d], y + dy[d], d if turning else 0, gx, gy, h_kind, turn_h, h_turn, 0.0)
        if learned.shape[0] > 0 and learned[ns] > h:
            h = learned[ns]
        free, used = _push(rk, rs, rn, heads, free, used, np.uint64(0), cost + h, ns)
    queue[0], queue[1], queue[2], queue[3] = free, used, n, 0
    return n


@njit(cache=True)
def _reopen(s: int, flags: np.ndarray, g: np.ndarray, rk: np.ndarray, rs: np.ndarray, rn: np.ndarray,
            heads: np.ndarray, queue: np.ndarray) -> None:
    """Put the goal state found first back on the open list (at f = its g), to be expanded while the
    search collects arrivals: a loop on through the goal may arrive in another heading for less than
    turning there."""
    flags[s] &= ~_CLOSED
    free, used = _push(rk, rs, rn, heads, queue[0], queue[1], np.uint64(queue[3]), g[s], s)
    queue[0], queue[1], queue[2] = free, used, queue[2] + 1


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


@njit(cache=True)
def _reverse(blocked: np.ndarray, cell_cost: np.ndarray, off: np.ndarray, step: np.ndarray, goal: int,
             n_buckets: int, dist: np.ndarray, dead: np.ndarray, nxt: np.ndarray, prv: np.ndarray) -> int:
    """Dijkstra over cells from the goal: dist[c] becomes the least length (plus entry costs) of any
    route from c to the goal by the search's moves, and dead[c] is cleared for every cell reached.
    Returns how many cells it reached.

    No move costs less than one cell, so the open list is Dial's: buckets one cell wide in a ring of
    `n_buckets` (a power of two above the dearest move). A cell in the bucket being emptied cannot be
    improved by another in it (that would cost at least one more), so any order within a bucket is
    exact, and every operation is O(1). Each open cell is in one bucket's doubly linked list
    (`nxt`, `prv`: one per cell), unlinked when it improves, so the open list needs no more room.
    """
    n_moves = off.shape[0]
    costly = cell_cost.shape[0] > 0
    ring = n_buckets - 1
    heads = np.full(n_buckets, -1, dtype=np.int64)
    if blocked[goal]:
        return 0
    dist[goal] = 0.0
    heads[0], nxt[goal], prv[goal] = goal, -1, -1
    size, bucket, reached = 1, 0, 0
    while size > 0:
        b = bucket & ring
        u = heads[b]
        if u < 0:
            bucket += 1
            continue
        w = nxt[u]
        heads[b] = w
        if w >= 0:
            prv[w] = -1
        size -= 1
        dead[u] = 0
        reached += 1
        # A move from v into u pays u's entry cost; the moves are symmetric, and so is the rule that
        # a diagonal may not cut a blocked corner (both ways it passes the same two cells).
        du = dist[u] + cell_cost[u] if costly else dist[u]
        for d in range(n_moves):
            v = u + off[d]
            if blocked[v] or not dead[v]:
                continue
            if d & 1 and n_moves == 8 and (blocked[u + off[d - 1]] or blocked[u + off[(d + 1) & 7]]):
                continue
            nd = du + step[d]
            old = dist[v]
            if nd < old:
                if old < np.inf:  # open already: out of its bucket
                    p = prv[v]
                    w = nxt[v]
                    if p >= 0:
                        nxt[p] = w
                    else:
                        heads[np.int64(old) & ring] = w
                    if w >= 0:
                        prv[w] = p
                else:
                    size += 1
                dist[v] = nd
                b = np.int64(nd) & ring
                w = heads[b]
                nxt[v], prv[v] = w, -1
                if w >= 0:
                    prv[w] = v
                heads[b] = v
    return reached


@njit(cache=True)
def _rekey(goal: int, row: int, shift: int, geo_kind: int, turn_h: bool, h_turn: np.ndarray, field: np.ndarray,
           learned: np.ndarray, g: np.ndarray, flags: np.ndarray, touched: np.ndarray, n_touched: int,
           rk: np.ndarray, rs: np.ndarray, rn: np.ndarray, heads: np.ndarray, queue: np.ndarray) -> None:
    """Rebuild the open list of a search under way with the distance field's heuristic.

    Every state with a g that is not closed is open; it goes back in once, keyed on g + the field's h,
    which is at least the geometric h it had (so no key falls below the heap's last minimum). The
    closed states keep their optimal g, and the search goes on as A* with the new consistent
    heuristic: still exact. States whose cell cannot reach the goal are dropped, but for a start
    state standing in a blocked cell (the field has no value there), which keeps its geometric h.
    """
    everything = n_touched >= touched.shape[0]
    n = g.shape[0] if everything else n_touched
    mask = (1 << shift) - 1
    gy = goal // row
    gx = goal - gy * row
    last = np.uint64(queue[3])
    heads[:] = -1
    free, used, size = -1, 0, 0
    for i in range(n):
        s = i if everything else touched[i]
        if g[s] == np.inf or flags[s] & _CLOSED:
            continue
        cell = s >> shift
        y = cell // row
        x = cell - y * row
        hf = field[cell]
        if hf < np.inf:
            h = _h(x, y, s & mask, gx, gy, H_FIELD, turn_h, h_turn, hf)
        elif flags[s] & _NO_PARENT == _NO_PARENT:
            h = _h(x, y, s & mask, gx, gy, geo_kind, turn_h, h_turn, 0.0)
        else:
            continue
        if learned.shape[0] > 0 and learned[s] > h:
            h = learned[s]
        free, used = _push(rk, rs, rn, heads, free, used, last, g[s] + h, s)
        size += 1
    queue[0], queue[1], queue[2] = free, used, size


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


class _StateBuffers:
    """One search's per-state arrays: g (inf: not reached), the flag byte, the states touched (so that the next
    search resets only those: up to 1/16 of all) and the radix heap's entries."""

    def __init__(self, n_states: int) -> None:
        index = np.int32 if n_states < 2**31 else np.int64
        self.n_states = n_states
        self.g = np.full(n_states, np.inf)
        self.flags = np.zeros(n_states, dtype=np.uint8)
        self.touched = np.empty(max(1024, n_states // 16), dtype=index)
        capacity = max(1024, min(n_states, 1 << 16))
        self.rk = np.empty(capacity, dtype=np.uint64)
        self.rs = np.empty(capacity, dtype=index)
        self.rn = np.empty(capacity, dtype=index)

    def grow(self) -> None:
        """Twice the room in the radix heap."""
        self.rk, self.rs, self.rn = (np.concatenate([a, np.empty_like(a)]) for a in (self.rk, self.rs, self.rn))

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.g, self.flags, self.touched, self.rk, self.rs, self.rn))


class _StatePool:
    """The state buffers of the last workspace gone, kept for the next one of the same size: a replan, the next
    query on a map. A fresh set costs writing inf to every state's g and the page faults of new memory, on a
    2048 x 2048 map about as much as a short search; one handed on is clean already (every search resets the
    states it touched, in a `finally`). A workspace takes a set for itself alone and gives it back when it is
    garbage, so two alive at once never share one. One set is kept, of at most KEEP_BYTES. Threads (a fleet
    plans in several) take and give by a deque's pop and append, each one step under the interpreter's lock: no
    set goes to two workspaces, and the pure core needs no threading of its own."""

    KEEP_BYTES = 512 << 20

    def __init__(self) -> None:
        self._kept: deque[_StateBuffers] = deque(maxlen=1)

    def take(self, n_states: int) -> _StateBuffers:
        try:
            kept = self._kept.pop()
        except IndexError:
            return _StateBuffers(n_states)
        return kept if kept.n_states == n_states else _StateBuffers(n_states)

    def give(self, buffers: _StateBuffers) -> None:
        if buffers.nbytes <= self.KEEP_BYTES:
            self._kept.append(buffers)


_POOL = _StatePool()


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
        self._states = _POOL.take(n_states)
        weakref.finalize(self, _POOL.give, self._states)
        self.heads = np.full(65, -1, dtype=np.int64)
        self.queue = np.zeros(4, dtype=np.int64)
        self.learned = np.zeros(n_states if learn else 0)
        self.learned_goal: tuple[int, int] | None = None

    def cell_index(self, x: int, y: int) -> int:
        """Index of cell (x, y) in the padded grid."""
        return (y + self.pad) * self.row + x + self.pad

    def block(self, cells: np.ndarray) -> np.ndarray:
        """Mark (N, 2) cells (x, y) blocked; the learned heuristic stays valid. Returns their padded
        indices (for the distance fields to the same map)."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        index = (cells[:, 1] + self.pad) * self.row + cells[:, 0] + self.pad
        self.blocked[index] = 1
        return index

    def distance_field(self, goal: tuple[int, int]) -> DistanceField:
        """One reverse Dijkstra over cells from `goal`, by the same moves and costs as the search but
        for the turns: a quarter (4-connected) or an eighth of the (cell, heading) states.

        Entry costs above _FIELD_CELL_COST_CAP count as that much (a lower bound is all the field must
        be), which keeps the ring of buckets short.
        """
        t0 = time.perf_counter()
        n = self.blocked.shape[0]
        dist = np.full(n, np.inf)
        dead = np.ones(n, dtype=np.uint8)
        costs = np.minimum(self.cell_cost, _FIELD_CELL_COST_CAP)
        top = float(costs.max()) if costs.shape[0] else 0.0
        n_buckets = 1 << int(np.ceil(top + float(self.moves.step.max())) + 1).bit_length()
        links = np.int32 if n < 2**31 else np.int64
        reached = _reverse(self.blocked, costs, self.off, self.moves.step, self.cell_index(*goal), n_buckets,
                           dist, dead, np.empty(n, dtype=links), np.empty(n, dtype=links))
        return DistanceField(tuple(goal), dist, dead, reached, time.perf_counter() - t0)

    # The per-state arrays live in the workspace's _StateBuffers (handed on by _StatePool), read through these.
    @property
    def g(self) -> np.ndarray:
        return self._states.g

    @property
    def flags(self) -> np.ndarray:
        return self._states.flags

    @property
    def touched(self) -> np.ndarray:
        return self._states.touched

    @property
    def rk(self) -> np.ndarray:
        return self._states.rk

    @property
    def rs(self) -> np.ndarray:
        return self._states.rs

    @property
    def rn(self) -> np.ndarray:
        return self._states.rn

    def _grow(self) -> None:
        self._states.grow()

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
        field_source: Callable[[], DistanceField] | None = None,
        field_after: int = 0,
    ) -> SearchResult | None:
        """A* from `start` to `goal`; None when unreachable. Costs in cells.

        `turns` prices heading changes (None: they are free, as for classic A* over cells);
        `start_g[k]` is the cost already paid to face heading k at the start (inf: not
        allowed). With `collect_arrivals = U` the search goes on after the first
        arrival until f reaches its cost + U, and reports the best route arriving in
        each heading (for tours, where the next leg depends on it). With `field_source` (which gives
        the distance field to `goal`), the search starts with the geometric `h_kind` and after
        `field_after` expansions (0: at once) asks for the field and goes on with h = its distance
        + the turn bound, re-keying what is open: still exact, since both are consistent. Raises
        PlanningLimitError when `limits` are exceeded.
        """
        edge, dom, h_turn = self._costs(turns)
        turn_h = bool(h_turn.any())
        m, goal_cell = self.moves, self.cell_index(*goal)

        def seed() -> int:
            return _seed(self.cell_index(*start), start_g, goal_cell, self.row, self.shift, self.off, m.dx, m.dy,
                         m.step, self.blocked, self.cell_cost, h_kind, turn_h, h_turn, self.learned, self.g,
                         self.flags, self.touched, self.rk, self.rs, self.rn, self.heads, self.queue)

        def expand(budget: int, collect_f: float, n_touched: int,
                   field: DistanceField | None) -> tuple[int, int, int, int]:
            kind, blocked, dist = (h_kind, self.blocked, _NO_FIELD) if field is None else (H_FIELD, field.dead,
                                                                                             field.dist)
            return _expand(
                blocked, self.cell_cost, self.row, self.shift, self.off, m.dx, m.dy, edge, dom, turn_h, goal_cell,
                kind, h_turn, dist, self.learned, self.g, self.flags, self.touched, n_touched, self.rk, self.rs,
                self.rn, self.heads, self.queue, budget, collect_f,
            )

        return self._search(start, goal, h_kind, h_turn, seed, expand, limits, collect_arrivals,
                            field_source=field_source, field_after=field_after)

    def _search(
        self,
        start: tuple[int, int],
        goal: tuple[int, int],
        h_kind: int,
        h_turn: np.ndarray,
        seed: Callable[[], int],
        expand: Callable[[int, float, int, DistanceField | None], tuple[int, int, int, int]],
        limits: SearchLimits,
        collect_arrivals: float | None,
        *,
        field_source: Callable[[], DistanceField] | None = None,
        field_after: int = 0,
        expands_found: bool = False,
    ) -> SearchResult | None:
        """Run `seed()` (fill the open list from the start; returns the states it touched) and then
        `expand(budget, collect_f, n_touched, field)` (a kernel over this workspace's buffers, with the
        distance field once the search has switched to it, else None; returning status, found state,
        expansions and states touched) in slices until it finds the goal, runs dry or exceeds `limits`;
        grows the open list when it fills. `field_source` and `field_after` as run(); collecting
        arrivals, the goal state found first is put back on the open list to be expanded, unless the
        kernel expands it itself (`expands_found`)."""
        t0 = time.perf_counter()
        if tuple(start) == tuple(goal):
            # Already there: no move, so no rotation to pay either.
            return SearchResult(np.array([start], dtype=np.int64), 0.0, 0, time.perf_counter() - t0, heuristic="none")
        learn = self.learned.shape[0] > 0
        if learn and self.learned_goal != tuple(goal):
            self.learned[:] = 0.0  # learned distances are to one goal only
            self.learned_goal = tuple(goal)
        nh = self.n_headings
        goal_cell = self.cell_index(*goal)
        turn_h = bool(h_turn.any())
        expanded, found, collect_f = 0, -1, -1.0
        field: DistanceField | None = None
        heuristic, field_s = _H_NAMES[h_kind], 0.0
        # Until seed() says what it touched, a failure resets every state: the buffers must be clean for the
        # next search, here or in the next workspace they are handed to (_StatePool).
        n_touched = self.touched.shape[0]
        try:
            n_touched = seed()
            while True:
                budget = min(_SLICE_EXPANSIONS, limits.max_expansions - expanded)
                if field_source is not None and field is None:
                    if expanded >= field_after:
                        t1 = time.perf_counter()
                        field = field_source()
                        field_s = time.perf_counter() - t1
                        _rekey(goal_cell, self.row, self.shift, h_kind, turn_h, h_turn, field.dist, self.learned,
                               self.g, self.flags, self.touched, n_touched, self.rk, self.rs, self.rn,
                               self.heads, self.queue)
                        heuristic = f"{heuristic}+field" if expanded else "field"
                    else:
                        budget = min(budget, field_after - expanded)
                status, hit, n, n_touched = expand(budget, collect_f, n_touched, field)
                expanded += n
                if status == _FOUND and collect_f < 0.0:
                    found = hit
                    if collect_arrivals is not None and nh > 1:
                        # Go on: other arrival headings may still be worth more than a turn on the spot.
                        # (No lower than the key it was found at: rounding may leave that an ulp above g.)
                        found_f = float(self.queue[3:4].view(np.float64)[0])
                        collect_f = max(float(self.g[found]) + collect_arrivals, found_f)
                        if not expands_found:
                            if self.queue[1] >= self.rk.shape[0]:
                                self._grow()
                            _reopen(found, self.flags, self.g, self.rk, self.rs, self.rn, self.heads, self.queue)
                        continue
                if status == _FOUND or (status == _EXHAUSTED and found >= 0):
                    best = self._result(start, found, expanded, t0, goal_cell if collect_f >= 0.0 else -1)
                    return replace(best, heuristic=heuristic, field_s=field_s)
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

    def _route(self, start: tuple[int, int], state: int, expanded: int, t0: float) -> SearchResult:
        cells, first = _trace(state, self.flags, self.shift, self.off, self.row)
        mask = self.n_headings - 1
        cells = np.vstack([np.array([start], dtype=np.int64), cells])  # the trace ends at the first move
        return SearchResult(cells, float(self.g[state]), expanded, time.perf_counter() - t0, int(first & mask))

    def _result(self, start: tuple[int, int], found: int, expanded: int, t0: float, goal_cell: int) -> SearchResult:
        best = self._route(start, found, expanded, t0)
        if goal_cell < 0:
            return best
        arrivals = {}
        for k in range(self.n_headings):
            s = goal_cell * self.n_headings + k
            if self.flags[s] & _CLOSED:
                arrivals[k] = self._route(start, s, expanded, t0)
        return replace(best, arrivals=arrivals)
