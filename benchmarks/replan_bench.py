"""Incremental replanning: a rover drives its route, lidar adds obstacles ahead, it replans.

On a seeded 512x512 grid (25% blocked) the rover plans with `amended`, drives part
of the way, then obstacles appear on the route just ahead of it. Each replan from
the rover's cell and heading is timed three ways: the replanning planner (Adaptive A*
heuristic learned from earlier searches towards the same goal), a fresh search from
the same state (what a planner without memory does), and the full plan from the start.

    python benchmarks/replan_bench.py [--size 512] [--events 12] [--seed 11]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from rover_planner.planning.amended_astar import AmendedAStar
from rover_planner.planning.route import move_bearings

TURN_COST = 4.0  # cells


def timed(fn, *args):
    t0 = time.perf_counter()
    out = fn(*args)
    return out, (time.perf_counter() - t0) * 1000.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--events", type=int, default=12)
    ap.add_argument("--seed", type=int, default=11)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    n = args.size
    blocked = rng.random((n, n)) < 0.25
    start, goal = (4, 4), (n - 5, n - 5)
    blocked[start[1], start[0]] = blocked[goal[1], goal[0]] = False
    AmendedAStar(np.zeros((4, 4), dtype=bool), 4, 1.0).plan((0, 0), (3, 3))  # load the compiled core

    rover = AmendedAStar(blocked, 4, TURN_COST, replanning=True)
    first, full_ms = timed(rover.plan, start, goal)
    if first is None:
        print("no route on this seed; try another --seed")
        return 1
    print(f"# replanning on {n}x{n}, 25% blocked, turn cost {TURN_COST} cells, amended 4-connected")
    print(f"full plan from the start: {full_ms:.1f} ms, {first.expanded} expansions, route {len(first.cells)} cells")
    print(f"{'event':>5s} {'rover at':>12s} {'replan ms':>10s} {'exp':>8s} {'fresh ms':>9s} {'exp':>8s} "
          f"{'same cost':>9s}")
    route, here, heading = first, start, None
    replan_ms, fresh_ms, ratios_full = [], [], []
    for event in range(args.events):
        # Drive a stretch, then see a wall of 2-4 cells across the route a few cells ahead.
        i = min(len(route.cells) - 8, max(2, len(route.cells) // (args.events - event + 1)))
        if i < 2:
            break
        here = tuple(int(v) for v in route.cells[i])
        heading = float(move_bearings(route.cells[i - 1 : i + 1])[0])
        ahead = route.cells[i + 3 : i + 3 + int(rng.integers(2, 5))]
        rover.block(ahead)
        blocked[ahead[:, 1], ahead[:, 0]] = True
        fresh, f_ms = timed(lambda *a: AmendedAStar(blocked, 4, TURN_COST).plan(*a), here, goal, heading)
        again, r_ms = timed(rover.plan, here, goal, heading)
        if again is None or fresh is None:
            print(f"{event:5d} goal cut off")
            break
        same = abs(again.cost - fresh.cost) < 1e-9
        print(f"{event:5d} {here!s:>12s} {r_ms:10.2f} {again.expanded:8d} {f_ms:9.2f} {fresh.expanded:8d} {same!s:>9s}")
        replan_ms.append(r_ms)
        fresh_ms.append(f_ms)
        ratios_full.append(r_ms / full_ms)
        route = again
    if replan_ms:
        print(f"median replan {statistics.median(replan_ms):.2f} ms = {statistics.median(ratios_full):.2f}x the full "
              f"plan, {statistics.median(r / f for r, f in zip(replan_ms, fresh_ms, strict=True)):.2f}x a fresh search "
              "from the same state (fresh includes allocating its buffers)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
