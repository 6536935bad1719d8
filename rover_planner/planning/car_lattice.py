"""Routes a car can drive: an exact search over (cell, heading) with motion primitives, for vehicles
that cannot pivot (`vehicle.steering: ackermann`).

A car turns no tighter than its minimum turn radius and never on the spot, so a route of grid
cells with corners is one it cannot follow: it swings wide of every corner. As Nav2's Smac
Hybrid-A* and State Lattice planners do, this search moves between lattice states (a cell centre
and one of 8 headings, k * 45 degrees compass, the order of moves.neighbourhood(8)) only by
primitives a car can drive (`car_primitives`): one cell straight on (a diagonal one with both cells
beside it free, the Moving AI rule), or an arc of 45 or 90 degrees left or right of at least the turn
radius, padded with straight pieces so that it ends exactly on a cell centre in the new heading. Each
primitive knows the cells its centre line sweeps; all must be free, so the route's dense cells,
the concatenation of the swept cells, are neighbouring cells like any grid route's. The waypoints
(`route_marks`) are the ends of the primitives that turn, and a cell inside each 90-degree arc, so that
the vehicle, driving straight legs between them, stays close to the arcs.

The cost of a route is its length in cells (the arcs' own length, not the staircase of cells)
plus `change_cost` per 45-degree heading change (planner.py: the time cost's CORNER_TIE_S, or the
paper's turn cost per 45 degrees) plus the per-cell costs of the cells swept (the clearance
margin). The heuristic is the Euclidean distance to the goal: every primitive is at least as long
as its displacement, so it is consistent (octile is not: an arc's displacement can beat it), and
search_core's radix heap and driver keep the search exact. There is no dominance between
headings and no turning on the spot: the start states are the heading nearest the start heading
(any heading without one), and a tour's next leg starts in the heading the last arrived in.

Example:
    >>> import numpy as np
    >>> car = CarLattice(np.zeros((12, 12), dtype=bool), turn_radius_cells=2.0, change_cost=0.0)
    >>> r = car.plan((1, 1), (1, 9), start_heading=90.0)   # facing east, the goal 8 cells north
    >>> [car.primitives[p].turn for p in r.primitives]   # 90 left, on, on, 45 left, 45 right (45-degree steps)
    [-2, 0, 0, -1, 1]
    >>> r.cells[[0, -1]].tolist(), round(r.cost, 2), route_marks(r.primitives, car.primitives).tolist()
    ([[1, 1], [1, 9]], 9.76, [0, 2, 4, 6, 9, 12])
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from functools import lru_cache
from itertools import pairwise

import numpy as np
from numba import njit

from rover_planner.planning.amended_astar import tour_over_headings
from rover_planner.planning.moves import angle_between, neighbourhood
from rover_planner.planning.route import RouteMetrics
from rover_planner.planning.search_core import (
    _BUDGET,
    _CLOSED,
    _EXHAUSTED,
    _FOUND,
    _FULL,
    _NO_PARENT,
    H_EUCLIDEAN,
    SearchLimits,
    SearchResult,
    SearchWorkspace,
    _pop,
    _push,
    is_cached,
)
from rover_planner.planning.turn_cost import N_CLASSES

N_HEADINGS = 8
_SAMPLE = 1e-3  # cells between the samples of a primitive's centre line
_EDGE = 1e-6  # a sample this near a cell's edge is on the edge, in neither cell
# Collecting a tour leg's arrivals: a heading that costs more than the best arrival plus a full circle
# (2 pi R, its 8 heading changes) and LOOP_SLACK_CELLS is not considered for the next leg.
LOOP_SLACK_CELLS = 4.0
# Backing up is dearer than driving on (Nav2's Smac planners' reverse_penalty default): a car sees less
# behind it (a forward lidar nothing), so of two routes that both reverse, the one that backs less wins.
REVERSE_PENALTY = 2.0


@dataclass(frozen=True)
class Primitive:
    """One move of the lattice, from a cell centre facing `start` to the centre `(dx, dy)` cells away
    facing `end` (heading indices, k * 45 degrees compass).

    Attributes:
        turn: the heading change in steps of 45 degrees, negative to the left: -2, -1, 0 (straight on), 1, 2.
        length: of the centre line, in cells.
        radius: of its arc, in cells (0: straight).
        swept (int64[n, 2]): the cells the centre line enters, in order, 8-connected, ending at (dx, dy).
        clear (int64[m, 2]): the cells that must be free: `swept`, and both cells beside each diagonal step.
        via: for a 90-degree arc, the index into `swept` of a cell that is a waypoint too, so that the three
            straight legs through it split the turn (at most 37 degrees each from a radius of 3 cells on);
            -1 for the others.
        reverse: driven backing up (the car faces `start`, moves tail first, and faces `end` after).
        cusp: it begins by changing gear (forward to reverse or back): the car stops there first.

    `start` and `end` are lattice headings: k * 45 degrees compass, plus 8 in reverse gear on a lattice
    that reverses (`reversing_primitives`).
    """

    start: int
    end: int
    turn: int
    dx: int
    dy: int
    length: float
    radius: float
    swept: np.ndarray
    clear: np.ndarray
    via: int = -1
    reverse: bool = False
    cusp: bool = False


def _unit(k: int) -> np.ndarray:
    a = math.radians(45.0 * k)
    return np.array([math.sin(a), math.cos(a)])


def _right_of(k: int) -> np.ndarray:
    a = math.radians(45.0 * k)
    return np.array([math.cos(a), -math.sin(a)])


def _shortest_turn(k: int, turn: int, min_radius: float) -> tuple[int, int, float, float, float, float]:
    """The shortest straight-arc-straight from heading k turning `turn` * 45 degrees (negative: left) that
    ends on a cell centre, its arc at least `min_radius`: (dx, dy, length, radius, s, t), s and t the
    straight pieces before and after the arc.

    For an end cell E, s u0 + r A + t u1 = E (A: the chord of a unit arc) gives s and t falling linearly
    in r; an arc is shorter than the two tangents it replaces, so the widest arc that fits (s or t zero)
    is the shortest way to E."""
    u0, u1 = _unit(k), _unit(k + turn)
    chord = np.sign(turn) * (_right_of(k) - _right_of(k + turn))
    basis = np.column_stack([u0, u1])
    per_r = np.linalg.solve(basis, chord)  # how much s and t shrink per cell of radius: both > 0
    reach = math.ceil(3.0 * min_radius) + 3
    ends = np.stack(np.meshgrid(np.arange(-reach, reach + 1), np.arange(-reach, reach + 1), indexing="ij"),
                    axis=-1).reshape(-1, 2)
    free = np.linalg.solve(basis, ends.T.astype(float)).T  # s and t of a zero-radius "arc" to each end cell
    r = np.min(free / per_r, axis=1)
    st = free - r[:, None] * per_r
    length = st.sum(axis=1) + r * abs(turn) * math.pi / 4.0
    length[r < min_radius - 1e-9] = np.inf
    i = int(np.argmin(np.round(length, 9)))  # the first of equals, dx then dy ascending
    s, t = np.maximum(st[i], 0.0).tolist()
    return int(ends[i, 0]), int(ends[i, 1]), float(length[i]), float(r[i]), s, t


def _centre_line(k: int, turn: int, radius: float, s: float, t: float) -> np.ndarray:
    """Points every _SAMPLE cells along straight s, the arc, straight t, from (0, 0) facing k."""
    side = np.sign(turn)
    arc = radius * abs(turn) * math.pi / 4.0
    length = s + arc + t
    d = np.linspace(0.0, length, max(2, math.ceil(length / _SAMPLE) + 1))
    a = np.radians(45.0 * k) + side * np.clip(d - s, 0.0, arc) / radius
    # On the arc, the centre line is `radius` from the turn's centre, off to the side it turns to.
    from_start = side * radius * (_right_of(k)[None, :] - np.column_stack([np.cos(a), -np.sin(a)]))
    return np.minimum(d, s)[:, None] * _unit(k) + from_start + np.maximum(d - s - arc, 0.0)[:, None] * _unit(k + turn)


def _swept(points: np.ndarray) -> np.ndarray:
    """The cells (x, y) the centre line `points` passes through the inside of, in order, without the first
    (x for cell x spans x - 0.5 .. x + 0.5)."""
    cells = np.rint(points)
    inside = np.all(np.abs(points - cells) < 0.5 - _EDGE, axis=1)
    cells = cells[inside].astype(np.int64)
    keep = np.ones(len(cells), dtype=bool)
    keep[1:] = np.any(cells[1:] != cells[:-1], axis=1)
    return cells[keep][1:]


def _via(k: int, turn: int, swept: np.ndarray) -> int:
    """The swept cell that, as a waypoint between the two ends of an arc, keeps the sharpest heading change
    of the three straight legs' least (about a third of the turn at each); -1 for an arc into its neighbour
    cell (its chord turns half of the 90 degrees at each end)."""
    before, after = 45.0 * k, 45.0 * (k + turn)

    def sharpest(c: np.ndarray) -> float:
        to, on = np.degrees(np.arctan2(c[0], c[1])), np.degrees(np.arctan2(*(swept[-1] - c)))
        return float(max(angle_between(before, to), angle_between(to, on), angle_between(on, after)))

    return min(range(len(swept) - 1), key=lambda i: sharpest(swept[i]), default=-1)


def _with_corners(swept: np.ndarray) -> np.ndarray:
    """`swept`, and the two cells beside each diagonal step from (0, 0) along it."""
    out: list[tuple[int, int]] = []
    for (ax, ay), (bx, by) in pairwise([(0, 0), *map(tuple, swept.tolist())]):
        if ax != bx and ay != by:
            out += [(bx, ay), (ax, by)]
        out.append((bx, by))
    unique = list(dict.fromkeys(c for c in out if c != (0, 0)))
    return np.array(unique, dtype=np.int64).reshape(-1, 2)


def _rotated(p: Primitive, quarters: int) -> Primitive:
    """`p` turned clockwise by `quarters` * 90 degrees: (x, y) -> (y, -x) per quarter, exactly."""
    def turn(c: np.ndarray) -> np.ndarray:
        c = c.copy()
        for _ in range(quarters):
            c = np.column_stack([c[:, 1], -c[:, 0]])
        return c

    (dx, dy), = turn(np.array([[p.dx, p.dy]]))
    return Primitive((p.start + 2 * quarters) % N_HEADINGS, (p.end + 2 * quarters) % N_HEADINGS, p.turn, int(dx),
                     int(dy), p.length, p.radius, turn(p.swept), turn(p.clear), p.via)


TURNS = (0, -1, 1, -2, 2)  # the primitives leaving a heading, in order: straight, 45 left, right, 90 left, right


@lru_cache(maxsize=8)
def car_primitives(turn_radius_cells: float) -> tuple[Primitive, ...]:
    """The lattice's moves for a car turning no tighter than `turn_radius_cells`: for each start heading k
    (index 5 k + i) straight on, then the shortest turn of 45 degrees left and right, then of 90 (TURNS).
    Headings 0 (north) and 1 (north-east) are computed; the others are those turned by multiples of 90
    degrees. A turn's arc is the widest that ends on the nearest cell centre it can, so often wider than the
    turn radius (4.83 cells for 3.6 below: north to north-east ending 2 cells east and 4 north, arc and
    straight in one). The 90-degree arcs let that car turn round within 8 cells of width, where four
    45-degree ones, each ending on a cell centre, take 12: more than the warehouse's 3 m aisles leave the
    rover's centre (10 cells of 0.25 m).

    Example:
        >>> for p in car_primitives(3.6)[:5]:   # from north: straight on; 45 left, right; 90 left, right
        ...     print(p.start, p.end, (p.dx, p.dy), f"{p.length:.2f} r {p.radius:.2f}", p.swept.tolist())
        0 0 (0, 1) 1.00 r 0.00 [[0, 1]]
        0 7 (-2, 4) 4.62 r 4.83 [[0, 1], [0, 2], [-1, 2], [-1, 3], [-2, 4]]
        0 1 (2, 4) 4.62 r 4.83 [[0, 1], [0, 2], [1, 2], [1, 3], [2, 4]]
        0 6 (-4, 4) 6.28 r 4.00 [[0, 1], [0, 2], [-1, 2], [-1, 3], [-2, 3], [-2, 4], [-3, 4], [-4, 4]]
        0 2 (4, 4) 6.28 r 4.00 [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3], [2, 4], [3, 4], [4, 4]]
        >>> car_primitives(3.6)[4].via   # (1, 2): legs at 27, 56 and 90 degrees, no change above 34
        2
    """
    if not turn_radius_cells > 0:
        raise ValueError(f"turn_radius_cells must be > 0, not {turn_radius_cells}")
    base: list[Primitive] = []
    for k in (0, 1):
        for turn in TURNS:
            if turn == 0:
                step = np.rint(_unit(k)).astype(np.int64)
                swept = step.reshape(1, 2)
                base.append(Primitive(k, k, 0, int(step[0]), int(step[1]), float(np.hypot(*step)), 0.0, swept,
                                      _with_corners(swept)))
                continue
            dx, dy, length, radius, s, t = _shortest_turn(k, turn, turn_radius_cells)
            points = _centre_line(k, turn, radius, s, t)
            assert np.allclose(points[-1], (dx, dy), atol=1e-9), "a primitive must end on a cell centre"
            swept = _swept(points)
            assert tuple(swept[-1]) == (dx, dy) and len({*map(tuple, swept.tolist())}) == len(swept)
            assert np.abs(np.diff(np.vstack([[0, 0], swept]), axis=0)).max() == 1, "swept cells are neighbours"
            via = _via(k, turn, swept) if abs(turn) == 2 else -1
            base.append(Primitive(k, (k + turn) % N_HEADINGS, turn, dx, dy, length, radius, swept,
                                  _with_corners(swept), via))
    n = len(TURNS)
    return tuple(_rotated(base[n * (k % 2) + i], k // 2) for k in range(N_HEADINGS) for i in range(n))


def _backward(p: Primitive) -> Primitive:
    """`p` driven tail first the other way: from its end (still facing p.end) back to its start, facing
    p.start there; the cells it needs are p's, but for where it now starts and with where p started."""
    end = np.array([p.dx, p.dy])
    path = np.vstack([[0, 0], p.swept])[::-1] - end
    clear = [c for c in dict.fromkeys(map(tuple, (np.vstack([[0, 0], p.clear]) - end).tolist())) if c != (0, 0)]
    via = len(p.swept) - 2 - p.via if p.via >= 0 else -1  # the same cell, counted from the other end
    return replace(p, start=p.end, end=p.start, turn=-p.turn, dx=-p.dx, dy=-p.dy, swept=path[1:],
                   clear=np.array(clear, dtype=np.int64).reshape(-1, 2), via=via, reverse=True)


@lru_cache(maxsize=8)
def reversing_primitives(turn_radius_cells: float) -> tuple[Primitive, ...]:
    """The lattice of a car that may back up (Reeds-Shepp's moves on car_primitives' geometry): 16 lattice
    headings, k forward gear and k + 8 reverse gear, each leaving by car_primitives' 5 moves driven forward
    or tail first (`reverse`), a change of gear (`cusp`) included. The first 40 are car_primitives' own, in
    its order, so a route of forward moves indexes either table alike.

    Example:
        >>> table = reversing_primitives(3.6)
        >>> len(table), table[:40] == car_primitives(3.6)
        (160, True)
        >>> back = next(p for p in table if p.reverse and p.start == 0 and p.turn == 0)   # facing north, in gear
        >>> (back.dx, back.dy), back.end, back.cusp   # a cell south, facing north still, now in reverse gear
        ((0, -1), 8, True)
    """
    forward = car_primitives(turn_radius_cells)
    backward = tuple(_backward(p) for p in forward)
    out = list(forward)
    for from_reverse, moves in ((False, backward), (True, forward), (True, backward)):
        for q in moves:
            out.append(replace(q, start=q.start + 8 * from_reverse, end=q.end + 8 * q.reverse,
                               cusp=from_reverse != q.reverse))
    return tuple(out)


def heading_index(compass_deg: float) -> int:
    """The lattice heading nearest a compass bearing."""
    return int(np.argmin(angle_between(compass_deg, neighbourhood(N_HEADINGS).compass)))


@njit(cache=True)
def _expand_lattice(
    blocked: np.ndarray, cell_cost: np.ndarray, row: int, goal: int, leaving: np.ndarray, p_off: np.ndarray,
    p_end: np.ndarray, p_code: np.ndarray, p_dx: np.ndarray, p_dy: np.ndarray, p_cost: np.ndarray,
    clear_at: np.ndarray, clear_off: np.ndarray, swept_at: np.ndarray, swept_off: np.ndarray, g: np.ndarray,
    flags: np.ndarray, touched: np.ndarray, n_touched: int, rk: np.ndarray, rs: np.ndarray, rn: np.ndarray,
    heads: np.ndarray, queue: np.ndarray, budget: int, collect_f: float, shift: int,
) -> tuple[int, int, int, int]:
    """search_core._expand's loop over lattice states (cell << shift | lattice heading), moving by primitives
    (the state found at the goal expanded too): those leaving heading k are leaving[k]; primitive p needs every cell at
    clear_off[clear_at[p]:clear_at[p+1]] (offsets from its start) free, pays p_cost[p] and the cell costs
    of its swept cells, and ends p_off[p] away in heading p_end[p], where it is parent code p_code[p]."""
    n_leaving = leaving.shape[1]
    n_headings = 1 << shift
    mask = n_headings - 1
    costly = cell_cost.shape[0] > 0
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
        if used + n_leaving > rk.shape[0]:
            status = _FULL
            break
        s, free, last = _pop(rk, rs, rn, heads, free, last)
        size -= 1
        if flags[s] & _CLOSED:
            continue
        if collecting and rk[free] > collect_key:
            status = _FOUND
            break
        flags[s] |= _CLOSED
        expanded += 1
        cell = s >> shift
        gs = g[s]
        y = cell // row
        x = cell - y * row
        for j in range(n_leaving):
            p = leaving[s & mask, j]
            ok = True
            for c in range(clear_at[p], clear_at[p + 1]):
                if blocked[cell + clear_off[c]]:
                    ok = False
                    break
            if not ok:
                continue
            ns = ((cell + p_off[p]) << shift) + p_end[p]
            if flags[ns] & _CLOSED:
                continue
            ng = gs + p_cost[p]
            if costly:
                for c in range(swept_at[p], swept_at[p + 1]):
                    ng += cell_cost[cell + swept_off[c]]
            old = g[ns]
            if ng < old:
                if old == np.inf and n_touched < touched.shape[0]:
                    touched[n_touched] = ns
                    n_touched += 1
                g[ns] = ng
                flags[ns] = p_code[p]
                ox = gx - x - p_dx[p]
                oy = gy - y - p_dy[p]
                free, used = _push(rk, rs, rn, heads, free, used, last, ng + np.sqrt(float(ox * ox + oy * oy)), ns)
                size += 1
        if cell == goal:
            # Found, and expanded all the same: collecting arrivals, the cheapest way to reach the goal in
            # another heading may be a loop on from here (a grid search turns on the spot instead).
            if not collecting:
                status, found = _FOUND, s
                break
            arrived = 0
            for k in range(n_headings):
                arrived += (flags[(goal << shift) + k] & _CLOSED) != 0
            if arrived == n_headings:
                status = _FOUND
                break
    queue[0], queue[1], queue[2], queue[3] = free, used, size, np.int64(last)
    return status, found, expanded, n_touched


@njit(cache=True)
def _seed_lattice(s0: int, start_g: np.ndarray, ox: int, oy: int, g: np.ndarray, flags: np.ndarray,
                  touched: np.ndarray, rk: np.ndarray, rs: np.ndarray, rn: np.ndarray, heads: np.ndarray,
                  queue: np.ndarray) -> int:
    """Empty the open list and put in it the start states s0 + k, having paid start_g[k] to face k (inf: not),
    (ox, oy) from the goal; returns how many were touched.

    Unlike the grid search's (search_core._seed), the start is a state here: a car does not turn on the
    spot, so a start state leaves by every primitive of its heading, as any state does, and a later pass
    through the start cell in that heading, dearer than start_g[k], has nothing more to offer.
    """
    heads[:] = -1
    free, used, n = -1, 0, 0
    h = np.sqrt(float(ox * ox + oy * oy))
    for k in range(start_g.shape[0]):
        if start_g[k] < np.inf:
            s = s0 + k
            g[s] = start_g[k]
            flags[s] = _NO_PARENT
            touched[n] = s
            n += 1
            free, used = _push(rk, rs, rn, heads, free, used, np.uint64(0), start_g[k] + h, s)
    queue[0], queue[1], queue[2], queue[3] = free, used, n, 0
    return n


@njit(cache=True)
def _trace_lattice(found: int, flags: np.ndarray, arriving: np.ndarray, p_off: np.ndarray,
                   p_start: np.ndarray, shift: int) -> tuple[np.ndarray, int]:
    """The primitives from a start state to state `found`, in order, and that start state."""
    mask = (1 << shift) - 1
    n = 0
    s = found
    while flags[s] & _NO_PARENT != _NO_PARENT:
        p = arriving[s & mask, flags[s] & _NO_PARENT]
        s = (((s >> shift) - p_off[p]) << shift) + p_start[p]
        n += 1
    out = np.empty(n, dtype=np.int64)
    s = found
    for i in range(n - 1, -1, -1):
        p = arriving[s & mask, flags[s] & _NO_PARENT]
        out[i] = p
        s = (((s >> shift) - p_off[p]) << shift) + p_start[p]
    return out, s


def lattice_is_compiled() -> bool:
    """Whether the car lattice's kernels are in numba's on-disk cache."""
    return is_cached(_expand_lattice) and is_cached(_seed_lattice) and is_cached(_trace_lattice)


def _ragged(rows: list[np.ndarray], row: int) -> tuple[np.ndarray, np.ndarray]:
    """Cell offsets (N, 2) per primitive as one flat array of grid offsets, and where each one's begin."""
    at = np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(np.int64)
    flat = np.concatenate(rows)
    return at, (flat[:, 1] * row + flat[:, 0]).astype(np.int64)


class LatticeWorkspace(SearchWorkspace):
    """search_core's buffers and driver over lattice states: the grid padded as far as a primitive
    reaches, 8 lattice headings per cell (16 on a lattice that reverses), the primitive table as flat
    arrays for the kernel. A primitive costs its length (REVERSE_PENALTY times that backing up),
    `change_cost` per 45 degrees it turns and `cusp_cost` if it changes gear."""

    def __init__(self, blocked: np.ndarray, primitives: tuple[Primitive, ...], change_cost: float,
                 cell_cost: np.ndarray | None = None, cusp_cost: float = 0.0) -> None:
        reach = int(max(np.abs(p.clear).max() for p in primitives))
        n_headings = 2 * N_HEADINGS if any(p.reverse for p in primitives) else N_HEADINGS
        self._allocate(blocked, reach, n_headings, False, cell_cost)
        self.primitives = primitives
        n = len(primitives)
        self.p_start = np.array([p.start for p in primitives], dtype=np.int64)
        self.p_end = np.array([p.end for p in primitives], dtype=np.int64)
        self.p_dx = np.array([p.dx for p in primitives], dtype=np.int64)
        self.p_dy = np.array([p.dy for p in primitives], dtype=np.int64)
        self.p_off = self.p_dy * self.row + self.p_dx
        self.p_cost = np.array([p.length * (REVERSE_PENALTY if p.reverse else 1.0) + change_cost * abs(p.turn)
                                + cusp_cost * p.cusp for p in primitives])
        self.leaving = np.array([[i for i in range(n) if self.p_start[i] == k] for k in range(n_headings)],
                                dtype=np.int64)
        arriving = [[i for i in range(n) if self.p_end[i] == k] for k in range(n_headings)]
        assert max(map(len, arriving)) < _NO_PARENT, "parent codes must fit the flag byte's low nibble"
        self.arriving = np.array(arriving, dtype=np.int64)
        self.p_code = np.array([arriving[self.p_end[i]].index(i) for i in range(n)], dtype=np.uint8)
        self.clear_at, self.clear_off = _ragged([p.clear for p in primitives], self.row)
        self.swept_at, self.swept_off = _ragged([p.swept for p in primitives], self.row)
        self._no_bound = np.zeros((N_HEADINGS, N_CLASSES))

    def search(self, start: tuple[int, int], goal: tuple[int, int], start_g: np.ndarray,
               limits: SearchLimits = SearchLimits(), collect_arrivals: float | None = None) -> SearchResult | None:
        """The cheapest primitives from `start` (already facing heading k for start_g[k]; inf: not) to
        `goal` in any heading; None when none reaches it. `collect_arrivals` as SearchWorkspace.run."""
        goal_cell = self.cell_index(*goal)

        def seed() -> int:
            return _seed_lattice(self.cell_index(*start) * self.n_headings, start_g, start[0] - goal[0],
                                 start[1] - goal[1], self.g, self.flags, self.touched, self.rk, self.rs, self.rn,
                                 self.heads, self.queue)

        def expand(budget: int, collect_f: float, n_touched: int, field: None) -> tuple[int, int, int, int]:
            return _expand_lattice(
                self.blocked, self.cell_cost, self.row, goal_cell, self.leaving, self.p_off, self.p_end, self.p_code,
                self.p_dx, self.p_dy, self.p_cost, self.clear_at, self.clear_off, self.swept_at, self.swept_off,
                self.g, self.flags, self.touched, n_touched, self.rk, self.rs, self.rn, self.heads, self.queue,
                budget, collect_f, self.shift,
            )

        # The kernel expands the goal state it finds (a loop on from there may arrive in another heading).
        return self._search(start, goal, H_EUCLIDEAN, self._no_bound, seed, expand, limits, collect_arrivals,
                            expands_found=True)

    def _route(self, start: tuple[int, int], state: int, expanded: int, t0: float) -> SearchResult:
        prims, first = _trace_lattice(state, self.flags, self.arriving, self.p_off, self.p_start, self.shift)
        cell = first >> self.shift
        y, x = divmod(cell, self.row)
        cells = [np.array([[x - self.pad, y - self.pad]], dtype=np.int64)]
        for p in prims.tolist():
            cells.append(cells[-1][-1] + self.primitives[p].swept)
        return SearchResult(np.concatenate(cells), float(self.g[state]), expanded, time.perf_counter() - t0,
                            int(first & (self.n_headings - 1)), primitives=prims)


class CarLattice:
    """The car lattice bound to one map (cells a car's centre may be in), reusing its buffers across queries.

    `change_cost` (cells) is paid per 45-degree heading change; `cell_cost[y, x]` (cells) for every cell
    a primitive sweeps, as SearchWorkspace says. With `cusp_cost` (cells) the car may also back up
    (`reversing_primitives`), paying that at every change of gear and REVERSE_PENALTY per cell backed.
    """

    def __init__(self, blocked: np.ndarray, turn_radius_cells: float, change_cost: float,
                 cell_cost: np.ndarray | None = None, cusp_cost: float | None = None) -> None:
        self.turn_radius_cells = turn_radius_cells
        self.change_cost = change_cost
        self.primitives = (car_primitives if cusp_cost is None else reversing_primitives)(turn_radius_cells)
        self.workspace = LatticeWorkspace(blocked, self.primitives, change_cost, cell_cost, cusp_cost or 0.0)

    def start_costs(self, start_heading: float | None) -> np.ndarray:
        """Only the lattice heading nearest the start heading (a car does not turn on the spot), in either
        gear (it stands still: no cusp to pay); any heading without one."""
        costs = np.zeros(self.workspace.n_headings)
        if start_heading is not None:
            costs[:] = np.inf
            costs[heading_index(start_heading) :: N_HEADINGS] = 0.0
        return costs

    def plan(self, start: tuple[int, int], goal: tuple[int, int], start_heading: float | None = None,
             limits: SearchLimits = SearchLimits()) -> SearchResult | None:
        """The cheapest drivable route from `start` (facing compass `start_heading`) to `goal`; None if none."""
        return self.workspace.search(start, goal, self.start_costs(start_heading), limits)

    def plan_tour(self, start: tuple[int, int], goals: list[tuple[int, int]], start_heading: float | None = None,
                  limits: SearchLimits = SearchLimits(),
                  arrival_bound: float | None = None) -> tuple[SearchResult | None, int]:
        """The cheapest drivable route over `goals` in order, and the index of the first goal not reached
        (len(goals) when all are).

        By dynamic programming over the heading each leg arrives in, as AmendedAStar.plan_tour, but with
        no turning on the spot: the next leg starts in exactly the heading the last arrived in. A leg's
        arrivals are collected up to `arrival_bound` cells above its best (default: what driving a full
        circle costs, 2 pi R and 8 heading changes, plus LOOP_SLACK_CELLS), or until it has arrived in
        all 8 headings. A heading only reached for more is not considered, so a tour whose optimum needs
        such an arrival (a dearer approach to a goal that saves more than that on the next leg) is not
        found: the tour is then a little dearer than the best. Should no collected heading lead on at
        all (a goal at the end of a lane too narrow to turn in), the tour is searched again with every
        arrival collected, so that a tour is found whenever there is one. `arrival_bound=math.inf`
        makes tours exact, at the price of searching a leg's whole reachable map when some heading
        cannot arrive at its goal (seven times the expansions on a 512 x 512 Moving AI map).
        """
        loop = 2.0 * math.pi * self.turn_radius_cells + 8.0 * self.change_cost + LOOP_SLACK_CELLS
        bound = loop if arrival_bound is None else arrival_bound
        no_turn = np.where(np.eye(self.workspace.n_headings, dtype=bool), 0.0, np.inf)

        def tour(collect_up_to: float) -> tuple[SearchResult | None, int]:
            def leg(here: tuple[int, int], goal: tuple[int, int], start_g: np.ndarray,
                    collect: bool) -> SearchResult | None:
                return self.workspace.search(here, goal, start_g, limits, collect_up_to if collect else None)

            return tour_over_headings(leg, start, goals, self.start_costs(start_heading), no_turn)

        found, reached = tour(bound)
        if found is None and bound < math.inf:
            found, reached = tour(math.inf)
        return found, reached


def primitive_ends(primitives: np.ndarray, table: tuple[Primitive, ...]) -> np.ndarray:
    """Indices into the route's dense cells (the start first) of where each of its primitives ends."""
    return np.cumsum([len(table[p].swept) for p in primitives.tolist()], dtype=np.int64)


def route_marks(primitives: np.ndarray, table: tuple[Primitive, ...]) -> np.ndarray:
    """Indices into the route's dense cells of the waypoints between which straight legs follow the arcs:
    the ends of every primitive that turns, the `via` cell of each 90-degree one (the chord of a
    45-degree arc of radius R strays at most R (1 - cos 22.5 deg), 0.08 R, from it), and every cusp (where
    the car stops to change gear)."""
    ends = primitive_ends(primitives, table)
    starts = np.concatenate([[0], ends[:-1]]).astype(np.int64)
    turning = np.array([table[p].turn != 0 for p in primitives.tolist()], dtype=bool)
    via = np.array([table[p].via for p in primitives.tolist()], dtype=np.int64)
    marks = np.union1d(np.union1d(starts[turning], ends[turning]), starts[via >= 0] + 1 + via[via >= 0])
    return np.union1d(marks, cusp_marks(primitives, table))


def cusp_marks(primitives: np.ndarray, table: tuple[Primitive, ...]) -> np.ndarray:
    """Indices into the route's dense cells of its cusps, where the car stops to change gear (a gear chosen
    at the start, where it stands still, is none)."""
    ends = primitive_ends(primitives, table)
    starts = np.concatenate([[0], ends[:-1]]).astype(np.int64)
    cusp = np.array([table[p].cusp for p in primitives.tolist()], dtype=bool)
    return starts[cusp & (starts > 0)]


def reversed_legs(marks: np.ndarray, primitives: np.ndarray, table: tuple[Primitive, ...]) -> np.ndarray:
    """For each waypoint after the first (`marks`: indices into the route's dense cells, cusps among them),
    whether the leg to it is driven backing up."""
    backing = np.array([table[p].reverse for p in primitives.tolist()], dtype=bool)
    if not backing.any():
        return np.zeros(max(len(marks) - 1, 0), dtype=bool)
    owner = np.searchsorted(primitive_ends(primitives, table), np.asarray(marks[1:]), side="left")
    return backing[np.minimum(owner, len(backing) - 1)]


def lattice_metrics(primitives: np.ndarray, table: tuple[Primitive, ...], resolution: float,
                    change_cost_m: float, cusp_cost_m: float = 0.0) -> RouteMetrics:
    """A car route measured as it is driven: the length of its centre line (arcs as arcs), its turns (runs of
    45-degree changes the same way: a corner driven as one), the degrees turned, and its cost in metres
    (length, REVERSE_PENALTY times it backing up, plus `change_cost_m` per 45 degrees and `cusp_cost_m` per
    change of gear; the per-cell margin is not a distance and is left out)."""
    prims = [table[p] for p in primitives.tolist()]
    turns = [p.turn for p in prims]
    changes = sum(1 for t in turns if t)
    corners = sum(1 for i, t in enumerate(turns) if t and (i == 0 or turns[i - 1] != t))
    length = sum(p.length for p in prims) * resolution
    backed = sum(p.length for p in prims if p.reverse) * resolution
    cusps = sum(p.cusp for p in prims)
    cost = length + (REVERSE_PENALTY - 1.0) * backed + change_cost_m * changes + cusp_cost_m * cusps
    return RouteMetrics(length, corners, 45.0 * changes, cost)
